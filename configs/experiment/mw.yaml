# @package _global_
# Meta-World, the paper's settings (Appendix A): 30 epochs of the 6 x 6 x 120 GPT. Compose with any
# method: `wldm train experiment=mw method=vbet`.
defaults:
  - override /env: metaworld
  - override /model: metaworld
dataset: data/mw
epochs: 30
# Measured on the training combinations (results/README.md, "Meta-World, `standardise`"): raw, the button moves
# its state dimensions 21x less than the door its angle, and neither policy reads a held-out button opening;
# standardised by the training split's mean and std, at the quick profile's 3 epochs over seeds 0-2, WL-DM
# completes 2.99 ± 0.10 of 4 tasks (raw 2.06 ± 0.18) and V-BET 2.19 ± 0.13 (raw 1.41 ± 0.18). Raw (C-BeT's):
# model.standardise_obs=false.
model:
  standardise_obs: true
ib_alphas:               # the weights of WL-DM's information bottleneck here (every method with the IB reads them)
  alpha1: {kind: delayed, value: 1.0e-3, start: 10}  # 0 for 10 epochs, then 1e-3
  alpha2: 10.0
