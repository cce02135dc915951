# An exploratory grid beside the paper's tables: `wldm reproduce vdt_offset_scale [--suite ...] [--quick]`.
vdt_offset_scale:           # V-DT under a lighter weight of C-BeT's offset loss (method.offset_loss_scale, C-BeT's 1000 for every
                            # method): the weight that rewards copying the previous action's offset
  - {label: "vdt offset_loss_scale=1000", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "1000"}}
  - {label: "vdt offset_loss_scale=100", method: vdt, overrides: [method.offset_loss_scale=100.0, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "100"}}
