# @package _global_
# Meta-World, paper settings (Appendix A): 30 epochs, 6 layers, 6 heads, hidden 120.
defaults:
  - override /env: metaworld
  - override /method: vip
dataset: data/mw
epochs: 30
model: {hidden: 120, layers: 6, heads: 6}
