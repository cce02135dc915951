# @package _global_
# Meta-World, the paper's settings (Appendix A): 30 epochs of the 6 x 6 x 120 GPT. Compose with any
# method: `wldm train experiment=mw method=vbet`.
defaults:
  - override /env: metaworld
  - override /model: metaworld
dataset: data/mw
epochs: 30
# Standardised observations and state frames (training split's mean and std): raw, a button press barely moves
# the state, and neither policy reads a held-out button opening. Why: results/notes/metaworld-standardised-observations.md.
# C-BeT's raw input: model.standardise_obs=false.
model:
  standardise_obs: true
ib_alphas:               # the weights of WL-DM's information bottleneck here (every method with the IB reads them)
  alpha1: {kind: delayed, value: 1.0e-3, start: 10}  # 0 for 10 epochs, then 1e-3 (the paper's Table 8 cell)
  alpha2: 10.0
# C-BeT's offset weight (method.offset_loss_scale, 1000) for the methods whose trunk reads past actions (V-DT and
# WL-DM on it): at 1000 V-DT copies its previous action on these executed labels and completes nothing; 100 was
# chosen on the training orders over 3 (data, training) pairs (results/notes/2026-12-24-metaworld-data-and-vdt.md).
past_action_offset_loss_scale: 100.0
# ... and past-motion dropout (method.trunk.history_dropout): in half the training windows the whole action history is
# hidden, so those windows are acted on from the observations and the video. With the offset weight at 100 it lifts
# V-DT to V-BET's level on the training orders, chosen there over 3 (data, training) pairs (the same note).
past_action_history_dropout: 0.5
