# WL-DM + V-DT (Appendix D.5): the IB terms on the dt backbone.
defaults:
  - wldm
  - _self_
name: wldm_vdt
backbone: dt
trunk:
  history_dropout: ${oc.select:past_action_history_dropout,0.0}  # V-DT's past-motion dropout, the suite's
offset_loss_scale: ${oc.select:past_action_offset_loss_scale,1000.0}  # the suite's, for a trunk that reads past
                                                                      # actions (configs/experiment/mw.yaml); else C-BeT's
