# An exploratory grid beside the paper's tables: `wldm reproduce vima_actions [--suite ...] [--quick]`.
vima_actions:               # VIMA reading observations only (Table 1's row) or, as the paper's Appendix A has it, "both
                            # observations and actions in the trajectory" (method.trunk.actions); the action-reading row
                            # at Meta-World's V-DT offset weight (100), the remedy for a trunk that reads past actions,
                            # alone and with past-motion dropout 0.5 (V-DT's remedies: configs/studies/vdt_history_dropout.yaml)
  - {label: vima, method: vima, grid: {row: VIMA, col: observations}}
  - {label: "vima actions=true offset_loss_scale=100", method: vima, overrides: [+method.trunk.actions=true, method.offset_loss_scale=100.0], grid: {row: VIMA, col: "observations and actions"}}
  - {label: "vima actions=true offset_loss_scale=100 history_dropout=0.5", method: vima, overrides: [+method.trunk.actions=true, method.offset_loss_scale=100.0, +method.trunk.history_dropout=0.5], grid: {row: "VIMA, offset 100, history dropout 0.5", col: "observations and actions"}}
