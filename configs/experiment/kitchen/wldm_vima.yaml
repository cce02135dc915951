# @package _global_
# Franka Kitchen, paper settings (Appendix A): 10 epochs; data from `wldm collect --suite kitchen --out data/kitchen`.
defaults:
  - override /env: kitchen
  - override /model: kitchen
  - override /method: wldm_vima
dataset: data/kitchen
epochs: 10
# alpha1 = 1e-2, alpha2 = 1e-1 (Appendix A, Kitchen)
method:
  alpha1: 1.0e-2
  alpha2: 1.0e-1
