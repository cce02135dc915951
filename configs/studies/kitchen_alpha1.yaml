# An exploratory grid beside the paper's tables: `wldm reproduce kitchen_alpha1 [--suite ...] [--quick]`.
kitchen_alpha1:             # WL-DM's alpha1 on Kitchen (constant, alpha2 = 0.1; `--suite kitchen`), from none (w/o MI-)
                            # through the suite's (1.7e-4: the paper's 1e-2 averaged over h_v's 60 dimensions) to the
                            # paper's 1e-2 summed: choose it with validation.enabled=true, on the training combinations
  - wldm_no_mi_minus
  - wldm
  - {label: "wldm a1=1e-3", method: wldm, overrides: [method.alpha1=1.0e-3]}
  - {label: "wldm a1=3e-3", method: wldm, overrides: [method.alpha1=3.0e-3]}
  - {label: "wldm a1=1e-2", method: wldm, overrides: [method.alpha1=1.0e-2]}
