# ViP (Appendix D.3): contrastively trained video embedding conditions the policy.
name: vip
backbone: vip
loss: vip
prior: null
mi_minus: false
mi_plus: false
deterministic: true
contrastive_weight: 0.1  # the InfoNCE term's weight
temperature: 0.1
keep: 0.6                # the share of frames each of the two views keeps
