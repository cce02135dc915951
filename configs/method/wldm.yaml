# WL-DM: GPT (C-BeT) trunk + information bottleneck (prior KL and skill decoder).
name: wldm
backbone: gpt
loss: wldm
prior: video             # video | state_only (the paper's "w ∅")
mi_minus: true
mi_plus: true
alpha1: 1.0e-3           # number or schedule, e.g. {kind: delayed, value: 1.0e-3, start: 10}
alpha2: 10.0
ib_positions: last       # the prior BC and the KL at the window step whose segment f_t..f_{t+L} it is (Sec. 4.3)
deterministic: false
