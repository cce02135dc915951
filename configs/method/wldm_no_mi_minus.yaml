# Ablation "w/o MI-": no prior, no KL.
defaults:
  - wldm
  - _self_
name: wldm_no_mi_minus
mi_minus: false
prior: null
