# @package _global_
# Meta-World, the paper's settings (Appendix A): 30 epochs of the 6 x 6 x 120 GPT. Compose with any
# method: `wldm train experiment=mw method=vbet`.
defaults:
  - override /env: metaworld
  - override /model: metaworld
dataset: data/mw
epochs: 30
ib_alphas:               # the weights of WL-DM's information bottleneck here (every method with the IB reads them)
  alpha1: {kind: delayed, value: 1.0e-3, start: 10}  # 0 for 10 epochs, then 1e-3
  alpha2: 10.0
