# Ablation "w/o MI+": no skill decoder term.
defaults:
  - wldm
  - _self_
name: wldm_no_mi_plus
mi_plus: false
