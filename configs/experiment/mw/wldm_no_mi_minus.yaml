# @package _global_
# Meta-World, paper settings (Appendix A): 30 epochs, 6 layers, 6 heads, hidden 120.
defaults:
  - override /env: metaworld
  - override /model: metaworld
  - override /method: wldm_no_mi_minus
dataset: data/mw
epochs: 30
# alpha1 = 0 for 10 epochs then 1e-3; alpha2 = 10
method:
  alpha1: {kind: delayed, value: 1.0e-3, start: 10}
  alpha2: 10.0
