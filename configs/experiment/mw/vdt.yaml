# @package _global_
# Meta-World, paper settings (Appendix A): 30 epochs, 6 layers, 6 heads, hidden 120.
defaults:
  - override /env: metaworld
  - override /model: metaworld
  - override /method: vdt
dataset: data/mw
epochs: 30
