# The settings of a trunk that reads past actions (dt), shared by every method on it (vdt, wldm_vdt): the remedies
# against copying a_{t-1}, and the offset loss's weight.
trunk:
  action_dropout: 0.0    # share of past-action tokens hidden in training (against copying a_{t-1})
  action_noise: 0.0      # std of Gaussian noise on the visible past actions in training (the same aim)
  history_dropout: ${oc.select:past_action_history_dropout,0.0}  # share of windows whose whole action history is
                                                                   # hidden in training (past-motion dropout): the suite's
offset_loss_scale: ${oc.select:past_action_offset_loss_scale,1000.0}  # the suite's, for a trunk that reads past
                                                                      # actions (configs/experiment/mw.yaml); else C-BeT's
