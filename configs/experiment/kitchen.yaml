# @package _global_
# Franka Kitchen, the paper's settings (Appendix A): 10 epochs of the 3 x 3 x 60 GPT; data from
# `wldm collect --suite kitchen --out data/kitchen`. Compose with any method: `experiment=kitchen method=vbet`.
defaults:
  - override /env: kitchen
  - override /model: kitchen
dataset: data/kitchen
epochs: 10
# lr 1e-3 and no dropout: at this model and budget, C-BeT's dropout 0.1 and the paper's lr 3e-4 leave every
# learner far below the floor (results/notes/kitchen.md, "the video policy against the floor").
lr: 1.0e-3
# A cosine learning rate to zero over the epochs: it doubles the state-only floor at this budget
# (results/notes/kitchen.md, "a cosine learning rate").
lr_schedule: cosine
model:
  dropout: 0.0
# alpha1 1.7e-4: the paper's 1e-2 with its KL averaged over h_v's 60 dimensions (method.kl_reduction=mean
# method.alpha1=1.0e-2 trains the same); the paper's sum stalls WL-DM at the microwave. Chosen on the training
# combinations (results/notes/kitchen.md, "WL-DM's KL weight on data v4"). The paper's: method.alpha1=1.0e-2.
ib_alphas:               # the weights of WL-DM's information bottleneck here (every method with the IB reads them)
  alpha1: 1.6667e-4
  alpha2: 1.0e-1
