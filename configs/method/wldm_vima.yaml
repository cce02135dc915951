# WL-DM + VIMA (Appendix D.5): the IB terms on the vima backbone.
defaults:
  - wldm
  - _self_
name: wldm_vima
backbone: vima
