# An exploratory grid beside the paper's tables: `wldm reproduce kitchen_budget [--suite ...] [--quick]`.
kitchen_budget:             # the sample budget on Kitchen (`--suite kitchen`): the paper's 10 epochs at batch 64 (1.5 M
                            # samples; table1's rows, shared) against 2x and 4x the epochs, each on its own cosine; the
                            # state-only floor reaches 3.2 of 4 at 10 M samples and 2.05 at 1.5 M. V-BET first: it trains fastest
  - {label: vbet, method: vbet, grid: {row: V-BET, col: "10 epochs"}}
  - {label: "vbet epochs=20", method: vbet, overrides: [epochs=20], grid: {row: V-BET, col: "20 epochs"}}
  - {label: "vbet epochs=40", method: vbet, overrides: [epochs=40], grid: {row: V-BET, col: "40 epochs"}}
  - {label: wldm, method: wldm, grid: {row: WL-DM, col: "10 epochs"}}
  - {label: "wldm epochs=20", method: wldm, overrides: [epochs=20], grid: {row: WL-DM, col: "20 epochs"}}
