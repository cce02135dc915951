# An exploratory grid beside the paper's tables: `wldm reproduce kitchen_standardise [--suite ...] [--quick]`.
kitchen_standardise:        # Kitchen (`--suite kitchen`): observations and state video frames raw (C-BeT's and Kitchen's
                            # default: table1's rows, shared) against standardised by the training split's statistics
                            # (model.standardise_obs, Meta-World's default since it lifted V-BET there); the state-only
                            # floor standardises, and V-BET was last tried standardised on data v1, where nothing imitated
  - {label: vbet, method: vbet, grid: {row: V-BET, col: raw}}
  - {label: "vbet standardise_obs=true", method: vbet, overrides: [model.standardise_obs=true], grid: {row: V-BET, col: standardised}}
  - {label: wldm, method: wldm, grid: {row: WL-DM, col: raw}}
  - {label: "wldm standardise_obs=true", method: wldm, overrides: [model.standardise_obs=true], grid: {row: WL-DM, col: standardised}}
