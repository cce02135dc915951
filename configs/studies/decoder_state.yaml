# An exploratory grid beside the paper's tables: `wldm reproduce decoder_state [--suite ...] [--quick]`.
decoder_state:              # the decoders read s_t beside h_v, f_theta(a | s_t, h_v) (the paper's Eq. 1), against h_v alone
                            # (the first two rows are table1's)
  - wldm
  - vbet
  - {label: "wldm decoder_state", method: wldm, overrides: [model.decoder_state=true]}
  - {label: "vbet decoder_state", method: vbet, overrides: [model.decoder_state=true]}
