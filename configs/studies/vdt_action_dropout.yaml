# An exploratory grid beside the paper's tables: `wldm reproduce vdt_action_dropout [--suite ...] [--quick]`.
vdt_action_dropout:         # V-DT's past-action tokens hidden in training (method.trunk.action_dropout): at 0
                            # (table1's row, shared) it copies a_{t-1} and completes nothing at C-BeT's offset scale;
                            # at 1 it never sees an action (the control: the DT layout, V-BET's information)
  - {label: vdt, method: vdt, grid: {row: V-DT, col: "0"}}
  - {label: "vdt action_dropout=0.25", method: vdt, overrides: [method.trunk.action_dropout=0.25], grid: {row: V-DT, col: "0.25"}}
  - {label: "vdt action_dropout=0.5", method: vdt, overrides: [method.trunk.action_dropout=0.5], grid: {row: V-DT, col: "0.5"}}
  - {label: "vdt action_dropout=0.75", method: vdt, overrides: [method.trunk.action_dropout=0.75], grid: {row: V-DT, col: "0.75"}}
  - {label: "vdt action_dropout=1.0", method: vdt, overrides: [method.trunk.action_dropout=1.0], grid: {row: V-DT, col: "1 (no actions)"}}
