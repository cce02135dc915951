# An exploratory grid beside the paper's tables: `wldm reproduce vdt_action_noise [--suite ...] [--quick]`.
vdt_action_noise:           # V-DT's visible past actions blurred in training by Gaussian noise of this std
                            # (method.trunk.action_noise; Meta-World's actions spread 0.5-0.8 per dimension, 0.15 from
                            # one step to the next): the tokens always carry the action, as in a rollout, only coarsely
  - {label: vdt, method: vdt, grid: {row: V-DT, col: "0"}}
  - {label: "vdt action_noise=0.1", method: vdt, overrides: [method.trunk.action_noise=0.1], grid: {row: V-DT, col: "0.1"}}
  - {label: "vdt action_noise=0.3", method: vdt, overrides: [method.trunk.action_noise=0.3], grid: {row: V-DT, col: "0.3"}}
  - {label: "vdt action_noise=1.0", method: vdt, overrides: [method.trunk.action_noise=1.0], grid: {row: V-DT, col: "1.0"}}
