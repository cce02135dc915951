# VIMA: alternating cross-attention to the video and causal self-attention, BC only.
name: vima
backbone: vima
loss: bc
prior: null
mi_minus: false
mi_plus: false
deterministic: true
