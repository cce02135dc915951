# V-BET: the same GPT trunk, behaviour cloning only.
name: vbet
backbone: gpt
loss: bc
prior: null
mi_minus: false
mi_plus: false
deterministic: true
