# An exploratory grid beside the paper's tables: `wldm reproduce vdt_action_dropout [--suite ...] [--quick]`.
vdt_action_dropout:         # V-DT's past-action tokens hidden in training (method.trunk.action_dropout): at 0
                            # it copies a_{t-1} and completes nothing at C-BeT's offset scale;
                            # at 1 it never sees an action (the control: the DT layout, V-BET's information)
                            # every row at C-BeT's offset weight (1000), as measured before Meta-World's V-DT took 100
  - {label: "vdt offset_loss_scale=1000", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "0"}}
  - {label: "vdt action_dropout=0.25", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.action_dropout=0.25, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "0.25"}}
  - {label: "vdt action_dropout=0.5", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.action_dropout=0.5, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "0.5"}}
  - {label: "vdt action_dropout=0.75", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.action_dropout=0.75, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "0.75"}}
  - {label: "vdt action_dropout=1.0", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.action_dropout=1.0, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "1 (no actions)"}}
