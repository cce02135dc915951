# @package _global_
# Franka Kitchen, paper settings (Appendix A): 10 epochs; data from `wldm collect --suite kitchen --out data/kitchen`.
defaults:
  - override /env: kitchen
  - override /model: kitchen
  - override /method: vbet
dataset: data/kitchen
epochs: 10

