# V-DT: observation and action tokens after the video prefix, BC only.
defaults:
  - /method_parts/past_actions@_here_
  - _self_
name: vdt
backbone: dt
loss: bc
prior: null
mi_minus: false
mi_plus: false
deterministic: true
