# `wldm eval checkpoint=runs/wldm-seed0/last.pt [key=value ...]`
checkpoint: ???
imports: []              # modules imported first; a checkpoint trained with `imports` needs the same ones named here
trust_imports: false     # true: import whatever modules the checkpoint names (only for checkpoints you trust)
overwrite: false         # true: replace an earlier evaluation in out_dir (refused otherwise)
dataset: null            # default: the checkpoint's training dataset
allow_other_dataset: false  # true: evaluate on another dataset of the checkpoint's suite (its hash differs)
combos: test             # test (held-out) | train | [ODWB, ...]
split: null              # null: the held-out set the checkpoint trained against (its `split`); or another
videos_per_combo: 3      # paper protocol: 3 demo videos x 10 runs per combination
runs_per_video: 10
max_episode_steps: null  # null: the dataset's collection budget (1000 Meta-World, 500 Kitchen)
seed: 0
backend: batched         # batched (one in-process MultiTaskBatchEnv) | serial (SerialEnv) | parallel (ParallelEnv)
parallel: false          # true: shorthand for backend=parallel (one process per combination)
workers: 1               # >1: a MultiSyncCollector of this many processes shares the combinations
envs_per_combo: null     # env slots per combination sharing its episodes (null: one per video, 21 envs for 7 x 3)
sample: false            # false: the argmax bin; true: drawn from its logits as C-BeT acts (seeded by the episode)
history: null            # observations the policy keeps when acting (null: its training window; C-BeT runs Kitchen with 3)
threads: null
out_dir: null            # default: <checkpoint dir>/eval
progress: true
record_videos: 0         # rollout videos (demo beside rollout) for this many combinations
video_size: 128
video_format: gif        # gif | mp4 (mp4 needs imageio-ffmpeg)
diagnostics: false       # h_v probes (current / next / previous task), PCA plot, video dependence, bottleneck noise
log:
  csv: true              # the scalars (summary, per combination, probes) under <out_dir>/logs
  wandb: false           # an offline wandb run in <out_dir> with the scalars, the table, rollout videos, h_v plot
