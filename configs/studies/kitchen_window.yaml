# An exploratory grid beside the paper's tables: `wldm reproduce kitchen_window [--suite ...] [--quick]`.
kitchen_window:             # the training (and acting) window on Kitchen (`--suite kitchen`): the paper's 20 steps
                            # (table1's row, shared) against C-BeT's Kitchen window of 10 (train_kitchen_future_cond.yaml)
                            # and the floor's 4 (the state-only MLP that reaches 2.8 of 4 where V-BET stays at 2.3), 40 and 60;
                            # BC at every position gives a W-step window 64 x W labels per batch: `positions=20` keeps 20
  - {label: vbet, method: vbet, grid: {row: V-BET, col: "window 20"}}
  - {label: "vbet window=10", method: vbet, overrides: [windows.window=10], grid: {row: V-BET, col: "window 10"}}
  - {label: "vbet window=4", method: vbet, overrides: [windows.window=4], grid: {row: V-BET, col: "window 4"}}
  - {label: "vbet window=40", method: vbet, overrides: [windows.window=40], grid: {row: V-BET, col: "window 40"}}
  - {label: "vbet window=60", method: vbet, overrides: [windows.window=60], grid: {row: V-BET, col: "window 60"}}
  - {label: "vbet window=40 positions=20", method: vbet, overrides: [windows.window=40, method.positions=20],
     grid: {row: V-BET, col: "window 40, BC at its last 20"}}   # window 20's BC labels per batch, 40 steps of history
  - {label: wldm, method: wldm, grid: {row: WL-DM, col: "window 20"}}
  - {label: "wldm window=40", method: wldm, overrides: [windows.window=40], grid: {row: WL-DM, col: "window 40"}}
