# @package _global_
# Franka Kitchen, the paper's settings (Appendix A): 10 epochs of the 3 x 3 x 60 GPT; data from
# `wldm collect --suite kitchen --out data/kitchen`. Compose with any method: `experiment=kitchen method=vbet`.
defaults:
  - override /env: kitchen
  - override /model: kitchen
dataset: data/kitchen
epochs: 10
ib_alphas:               # the weights of WL-DM's information bottleneck here (every method with the IB reads them)
  alpha1: 1.0e-2
  alpha2: 1.0e-1
