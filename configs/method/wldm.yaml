# WL-DM: GPT (C-BeT) trunk + information bottleneck (prior KL and skill decoder).
name: wldm
backbone: gpt
loss: wldm
prior: video             # video | state_only (the paper's "w ∅")
mi_minus: true
mi_plus: true
alpha1: ${ib_alphas.alpha1}  # the suite's (configs/experiment/*); a number or schedule, e.g.
alpha2: ${ib_alphas.alpha2}  # method.alpha1="{kind: delayed, value: 1.0e-3, start: 10}"
kl_reduction: sum        # the KL summed over h_v's dimensions; mean: averaged (alpha1 then weighs 1/D as much)
ib_positions: last       # the prior BC and the KL at the window step whose segment f_t..f_{t+L} it is (Sec. 4.3)
deterministic: false
