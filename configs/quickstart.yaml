# `make run` / `wldm quickstart`: the small embedded default job, minutes on 2 CPU cores.
# Collect a small Meta-World dataset (all 24 orders), train WL-DM and V-BET briefly, evaluate
# them, the quick-profile policies committed in wldm/assets/quickstart (made by the command in its
# manifest.json) and the scripted expert (the ceiling) on the 7 held-out orders, the committed
# ones and the expert also on the 17 training orders, and print the Table-1 style success counts.
out_dir: outputs/quickstart
seed: 0
collect:
  combos: null             # null: all 24 orders
  demos_per_combo: 2
  workers: 2
methods: [wldm, vbet]
train:                     # overrides of configs/train.yaml
  - epochs=1
  - max_steps=300
  - batch_size=64
  - model.hidden=64
  - model.layers=2
  - model.heads=4
  - windows.video_frames=32
  - lr=1.0e-3
  - log.wandb=false
pretrained:                # the committed policies (wldm/assets/quickstart), on this run's demonstrations
  methods: [wldm, vbet]
  videos_per_combo: 1
  runs_per_video: 2        # on the held-out orders (1 on the training orders)
  video: true              # one GIF: the demonstration beside the first method's rollout
eval:
  videos_per_combo: 1
  runs_per_video: 1
  max_episode_steps: 1000
  sample: false            # the argmax bin; true: drawn from its logits (C-BeT)
