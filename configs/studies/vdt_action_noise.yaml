# An exploratory grid beside the paper's tables: `wldm reproduce vdt_action_noise [--suite ...] [--quick]`.
vdt_action_noise:           # V-DT's visible past actions blurred in training by Gaussian noise of this std
                            # (method.trunk.action_noise; Meta-World's actions spread 0.5-0.8 per dimension, 0.15 from
                            # one step to the next): the tokens always carry the action, as in a rollout, only coarsely
                            # every row at C-BeT's offset weight (1000), as measured before Meta-World's V-DT took 100
  - {label: "vdt offset_loss_scale=1000", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "0"}}
  - {label: "vdt action_noise=0.1", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.action_noise=0.1, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "0.1"}}
  - {label: "vdt action_noise=0.3", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.action_noise=0.3, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "0.3"}}
  - {label: "vdt action_noise=1.0", method: vdt, overrides: [method.offset_loss_scale=1000.0, method.trunk.action_noise=1.0, method.trunk.history_dropout=0.0], grid: {row: V-DT, col: "1.0"}}
