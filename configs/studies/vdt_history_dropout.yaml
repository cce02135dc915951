# An exploratory grid beside the paper's tables: `wldm reproduce vdt_history_dropout [--suite ...] [--quick]`.
vdt_history_dropout:        # V-DT on the default (executed) labels with its whole action history hidden in a share of
                            # the training windows (method.trunk.history_dropout, past-motion dropout)
                            # every row at C-BeT's offset weight (1000), as measured before Meta-World's V-DT took 100
                            # (the last row: at 100, with the dropout on top)
  - {label: "vdt offset_loss_scale=1000", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "0"}}
  - {label: "vdt history_dropout=0.5", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.history_dropout=0.5], grid: {row: V-DT, col: "0.5"}}
  - {label: "vdt offset_loss_scale=100 history_dropout=0.5", method: vdt, overrides: [method.offset_loss_scale=100.0, method.trunk.history_dropout=0.5], grid: {row: "V-DT, offset 100", col: "0.5"}}
