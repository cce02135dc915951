# @package _global_
# Franka Kitchen, the paper's settings (Appendix A): 10 epochs of the 3 x 3 x 60 GPT; data from
# `wldm collect --suite kitchen --out data/kitchen`. Compose with any method: `experiment=kitchen method=vbet`.
defaults:
  - override /env: kitchen
  - override /model: kitchen
dataset: data/kitchen
epochs: 10
# Measured on the training combinations (results/README.md, "Franka Kitchen: the video policy against the
# floor"): at 3 x 3 x 60 and the paper's 10 epochs, C-BeT's dropout 0.1 leaves V-BET at 0.24 of 4 tasks, 0.0 at
# 0.77; the paper's lr 3e-4 leaves the state-only floor at 0.86, 1e-3 at 2.18 (2 seeds).
lr: 1.0e-3
# Measured on the training combinations of data v5 at this budget (results/README.md, "a cosine learning rate"):
# the state-only floor completes 2.05 ± 0.26 of 4 tasks with the cosine, 0.92 ± 0.15 at a constant lr (C-BeT's);
# V-BET 2.34 with the cosine (seed 0) against 1.27-1.65 at a constant lr on data v4 (3 seeds).
lr_schedule: cosine
model:
  dropout: 0.0
# alpha1: the paper's 1e-2 stalls WL-DM at the microwave in every microwave-first order. 1.7e-4 is the paper's
# 1e-2 if its KL was averaged over h_v's 60 dimensions (method.kl_reduction=mean method.alpha1=1.0e-2 trains the
# same). Chosen on the training combinations (results/README.md, "WL-DM's KL weight on data v4"): 1.31 ± 0.11 of
# 4 tasks at 1.7e-4 (seeds 1, 2), 0.96 ± 0.47 at 1e-3 (3 seeds; seed 1 stalls), 0.62 at 3e-3 and 0.37 at 1e-2
# (seed 0), 1.38 without the KL (seed 0). The paper's, summed over dimensions: method.alpha1=1.0e-2.
ib_alphas:               # the weights of WL-DM's information bottleneck here (every method with the IB reads them)
  alpha1: 1.6667e-4
  alpha2: 1.0e-1
