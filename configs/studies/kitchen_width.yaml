# An exploratory grid beside the paper's tables: `wldm reproduce kitchen_width [--suite ...] [--quick]`.
kitchen_width:              # the model's width on Kitchen (`--suite kitchen`, full profile: --quick sets its own width):
                            # the paper's 3 x 3 x 60 (table1's rows, shared) against 3 x 3 x 120. At the paper's budget
                            # twice the steps lift the state-only floor (2.05 to 2.80) but not V-BET (2.34 to 2.36)
  - {label: vbet, method: vbet, grid: {row: V-BET, col: "hidden 60"}}
  - {label: "vbet hidden=120", method: vbet, overrides: [model.hidden=120], grid: {row: V-BET, col: "hidden 120"}}
  - {label: wldm, method: wldm, grid: {row: WL-DM, col: "hidden 60"}}
  - {label: "wldm hidden=120", method: wldm, overrides: [model.hidden=120], grid: {row: WL-DM, col: "hidden 120"}}
