# `wldm collect`: expert demonstrations of every combination (paper: 20 per combination).
suite: metaworld
combos: null            # null: all combinations of the suite (24 Meta-World orders)
demos_per_combo: 20
pixels: false           # also store rendered frames (pixel videos)
image_size: 64
camera: wldm_front
seed: 0
workers: 2              # ParallelEnv workers
max_episode_steps: 1000
n_clusters: 32          # action k-means bins (BeT head and skill labels)
max_passes: 4
frames_per_batch: 200
