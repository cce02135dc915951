# VIMA: alternating cross-attention to the video and causal self-attention, BC only. Its trajectory holds
# observations only: with actions too (+method.trunk.actions=true, the paper's Appendix A) it trails on the training
# orders, even with V-DT's remedies (configs/studies/vima_actions.yaml; results/notes/2026-12-25-*).
name: vima
backbone: vima
loss: bc
prior: null
mi_minus: false
mi_plus: false
deterministic: true
