# `wldm train [experiment=mw|kitchen] [method=wldm|vbet|...] [key=value ...]`
defaults:
  - _self_               # this file's values are the defaults; the groups below override them
  - env: metaworld
  - method: wldm
  - model: metaworld      # paper sizes: model=metaworld (6x6x120) | model=kitchen (3x3x60)
  - experiment: mw       # the suite's paper settings: env, model, data, epochs, IB weights (mw | kitchen)

method:                  # C-BeT's action decoder (jeffacce/play-to-policy), shared by every method and suite
  focal_gamma: 2.0       # focal loss of the bin classification
  offset_loss_scale: 1000.0  # x the true bin's offset squared error, averaged over action dimensions
  positions: all         # window steps that carry the BC loss: all | last | k (the last k steps)
model:
  dropout: 0.1           # C-BeT's MinGPT: on embeddings, attention and residuals (embd/attn/resid_pdrop)
  standardise_obs: false # true: observations and state video frames standardised by the training split's mean, std
  decoder_state: false   # true: the action (and prior, skill) decoders read the state token beside h_v, f_theta(a | s_t, h_v)
                         # (the paper's Eq. 1); false: h_v alone, which then carries the state through the IB's noise

imports: []              # the user's modules, imported first: trunks they register become backbones
                         # (with --config-dir for their method YAML; README "Add a backbone")
split: null              # null: the dataset's held-out combinations (the paper's); or another of the suite's
                         # (Meta-World: train15 = 9 held out, train20 = 4; the paper's Table 3)
frames: state            # video frames: state | pixels (the dataset must have them) | task (the one-hot of each
                         # step's task: an oracle video of the order and its segments, no states; a diagnosis)
seed: 0
device: cpu
max_steps: null          # stop after this many optimizer steps (quick runs)
batch_size: 64
lr: 3.0e-4
lr_schedule: constant    # constant (C-BeT's) | cosine: from lr to zero over the epochs' steps (max_steps stops on that curve)
weight_decay: 0.0        # C-BeT (train_kitchen_future_cond.yaml)
grad_clip: 1.0
threads: null            # torch intra-op threads (null: torch's default)
compile: false           # torch.compile the loss module
precision: fp32          # fp32 | bf16: torch.autocast mixed precision (weights and optimizer stay float32);
                         # ~1.3x faster training at the paper's sizes on CPUs with AMX/AVX512-BF16 (bench/RESULTS-train-bf16.md)
distributed: null        # data parallel (DDP) under torchrun: null = auto (WORLD_SIZE > 1) | true | false
windows:                 # paper: window 20, future L in [20, 40]
  window: 20
  video_frames: 64
  future_min: 20
  future_max: 40
  skill_min: 1
  skill_max: 10
  per_video: 4           # windows of one demonstration per group in a batch: its video is encoded once (exact); 1: plain shuffle
out_dir: runs/${method.name}-seed${seed}
resume: false            # true: continue out_dir's last.pt (same config and dataset; refused otherwise)
overwrite: false         # true: remove out_dir's earlier run (its last.pt, config.yaml, logs) and start afresh;
                         # without resume or overwrite, an out_dir that holds a run is refused
checkpoint_every: null   # optimizer steps between checkpoints (besides every epoch end)
log:
  every: 20              # optimizer steps between scalar logs
  csv: true
  wandb: true            # offline: no account, no network (sync later with `wandb sync`)
  tensorboard: false
  progress: true
