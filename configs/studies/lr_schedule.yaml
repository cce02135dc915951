# An exploratory grid beside the paper's tables: `wldm reproduce lr_schedule [--suite ...] [--quick]`.
lr_schedule:                # a constant learning rate (C-BeT's; Meta-World's default) against one annealed to 0 by a
                            # cosine over the run's steps (Kitchen's default); explicit on every row, so on either suite
                            # the row of its default schedule shares table1's run. V-BET first: it trains fastest
  - {label: "vbet lr=constant", method: vbet, overrides: [lr_schedule=constant], grid: {row: V-BET, col: constant}}
  - {label: "vbet lr=cosine", method: vbet, overrides: [lr_schedule=cosine], grid: {row: V-BET, col: cosine}}
  - {label: "wldm lr=constant", method: wldm, overrides: [lr_schedule=constant], grid: {row: WL-DM, col: constant}}
  - {label: "wldm lr=cosine", method: wldm, overrides: [lr_schedule=cosine], grid: {row: WL-DM, col: cosine}}
