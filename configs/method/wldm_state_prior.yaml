# Ablation "w ∅": the prior sees no video.
defaults:
  - wldm
  - _self_
name: wldm_state_prior
prior: state_only
