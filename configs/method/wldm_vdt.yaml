# WL-DM + V-DT (Appendix D.5): the IB terms on the dt backbone.
defaults:
  - wldm
  - /method_parts/past_actions@_here_
  - _self_
name: wldm_vdt
backbone: dt
