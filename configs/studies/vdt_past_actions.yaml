# An exploratory grid beside the paper's tables: `wldm reproduce vdt_past_actions [--suite ...] [--quick]`.
vdt_past_actions:           # V-DT on clean labels (expert.clean_labels=true data) reading, as its action history, the
                            # labels or what the expert executed (the actions that led to the window's states)
                            # every row at C-BeT's offset weight (1000), as measured before Meta-World's V-DT took 100
  - {label: "vdt offset_loss_scale=1000", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: labels}}
  - {label: "vdt past_actions=executed", method: vdt, overrides: [method.offset_loss_scale=1000.0, +method.past_actions=executed, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: executed}}
  - {label: "vdt past_actions=executed history_dropout=0.5", method: vdt, overrides: [method.offset_loss_scale=1000.0, +method.past_actions=executed, method.trunk.history_dropout=0.5], grid: {row: "V-DT, half the windows without history", col: executed}}
