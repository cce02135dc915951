# `wldm collect`: expert demonstrations of every combination (paper: 20 per combination).
suite: metaworld         # a registered suite; one of your own is registered by its module (imports)
imports: []             # the user's modules, e.g. [my_pkg.my_suite] (README "Add a suite")
combos: null            # null: the suite's 24 dataset combinations (17 train + 7 held out)
demos_per_combo: null    # null: the suite's default (20 Meta-World, 24 Kitchen)
pixels: false           # also store rendered frames (pixel videos)
image_size: 64
camera: null            # null: wldm_front (Meta-World), the env's view (Kitchen)
seed: 0
workers: 2              # worker processes; they also decide which replacements are kept (wldm/data/collect.py): the published data uses 2
max_episode_steps: null # null: the suite's budget (1000 Meta-World, 500 Kitchen)
n_clusters: 32          # action k-means bins (BeT head and skill labels)
max_passes: null         # null: 4 (Meta-World), 10 (Kitchen: some chains succeed ~60% of the time)
frames_per_batch: 200
expert: {}              # settings of the suite's expert to change (KitchenExpertConfig / ExpertConfig), e.g. expert.dart_std=0.1
