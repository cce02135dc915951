# `wldm reproduce table1 --suite metaworld|kitchen [--quick]`: collect (if needed), train, evaluate, tabulate.
defaults:
  # exploratory grids beside the paper's tables (configs/studies/NAME.yaml), each run as `wldm reproduce NAME`
  - studies@tables:
      - decoder_state
      - kitchen_alpha1
      - per_video
      - lr_schedule
      - kitchen_budget
      - kitchen_width
      - kitchen_window
      - standardise
      - kitchen_standardise
      - task_frames
      - told_order_budget
      - vdt_action_dropout
      - vdt_past_actions
      - vdt_history_dropout
      - vdt_offset_scale
      - vdt_action_noise
      - vima_actions
  - _self_
suite: metaworld
dataset: null               # null: data/mw (Meta-World) or data/kitchen; collected with the paper's defaults if missing
out_dir: outputs/reproduce
seed: 0
imports: []                 # the user's modules (their registered trunks), imported by every row (README "Add a backbone")
paired_data: false          # true: seed s also collects its own data (wldm collect --seed s, into <dataset>-seed<s>;
                            # seed 0 trains on dataset): each seed is a (data, training) pair, so the spread over
                            # seeds is the one a user meets, the data's draw as well as the training's
seeds: null                 # training seeds of every row, e.g. [0, 1, 2] (or --seeds 3); null: [seed]. The table
                            # gives each row's Avg as mean ± std over them, and the values per seed
results_dir: null           # the table's results JSON goes to <out_dir>/<table dir>/results.json; set (e.g.
                            # results_dir=results) to also merge it into <results_dir>/<table>-<suite>-<profile>.json:
                            # rows and seeds are added, none dropped, and a seed whose values differ is refused
checkpoint_every: null     # optimizer steps between each row's checkpoints (null: every epoch end); a killed run
                           # resumes from its rows' last checkpoints when the same command runs again
status_every: 300          # seconds between status lines (each row's step or phase) with --jobs > 1; 0: none
precision: fp32            # training precision of every row: fp32 | bf16 (autocast; ~1.3x faster at the paper's sizes
                           # on CPUs with AMX/AVX512-BF16); bf16 runs and tables get their own directories ("-bf16")
share_idle_cores: false    # with --jobs N: a row takes over the cores of rows that are done when none is queued
                           # (e.g. the last row of a table); faster, but a row's float rounding then depends on
                           # when the others finished, so reruns no longer give bit-identical results
reuse_evals: true          # a row whose checkpoint and protocol were evaluated already reads that evaluation back
                           # (its episodes are fixed by their seeds); false: evaluate again
stored_evals: []           # folders of evaluations' results.json files whose runs may be gone (e.g. committed):
                           # a row's seed whose every evaluation is there (same training config, seed, data hash
                           # and protocol) is read back instead of trained
launcher:                   # --launcher slurm|local: each (row, seed) one submitit job (wldm.reproduce.launch)
  kind: null                # null: this machine (--jobs N worker processes); slurm | local
  partition: null           # SLURM partition (null: the cluster's default)
  timeout_min: 60           # per job; a job that times out is requeued and resumes from its last checkpoint
  cpus_per_task: 1          # per job, and its torch threads unless --threads says otherwise
  gpus_per_node: 0
  mem_gb: null
  wait: true                # false (--no-wait): submit and return; the same command again builds the table
estimate:                   # `wldm reproduce TABLE --estimate`: each row timed briefly, the table's wall time projected
  steps: 50                 # optimizer steps timed per row, after
  warmup: 10                # steps not timed (kernels, allocator)
  eval_runs: 1              # runs per video of its evaluation (the protocol's time scales with them)
tables:
  table1: [wldm, vbet, vdt, vima]                                  # main comparison (Table 1)
  table2: [wldm, wldm_no_mi_plus, wldm_no_mi_minus, wldm_state_prior]  # ablations (Table 2; the last is "w ∅")
  table3:                     # training combinations (Table 3, Meta-World): 15, 17 (Table 1's rows, reused) and 20;
                              # each column is held out on its own combinations (train15: 9, train20: 4; Suite.splits),
                              # the same demonstrations re-split (k-means refitted on each training split)
    - {label: "wldm train15", method: wldm, overrides: [split=train15], grid: {row: WL-DM, col: "15 combos"}}
    - {label: "vbet train15", method: vbet, overrides: [split=train15], grid: {row: V-BET, col: "15 combos"}}
    - {label: "vdt train15", method: vdt, overrides: [split=train15], grid: {row: V-DT, col: "15 combos"}}
    - {label: "vima train15", method: vima, overrides: [split=train15], grid: {row: VIMA, col: "15 combos"}}
    - {label: wldm, method: wldm, grid: {row: WL-DM, col: "17 combos"}}
    - {label: vbet, method: vbet, grid: {row: V-BET, col: "17 combos"}}
    - {label: vdt, method: vdt, grid: {row: V-DT, col: "17 combos"}}
    - {label: vima, method: vima, grid: {row: VIMA, col: "17 combos"}}
    - {label: "wldm train20", method: wldm, overrides: [split=train20], grid: {row: WL-DM, col: "20 combos"}}
    - {label: "vbet train20", method: vbet, overrides: [split=train20], grid: {row: V-BET, col: "20 combos"}}
    - {label: "vdt train20", method: vdt, overrides: [split=train20], grid: {row: V-DT, col: "20 combos"}}
    - {label: "vima train20", method: vima, overrides: [split=train20], grid: {row: VIMA, col: "20 combos"}}
  table4:                     # demonstrations per combination (Table 4, Meta-World): 20 (Table 1's rows, reused) and 40,
                              # collected with the same seeds (its first 20 per combination are Table 1's but for replaced rejections)
    - {label: wldm, method: wldm, grid: {row: WL-DM, col: "20 videos"}}
    - {label: vbet, method: vbet, grid: {row: V-BET, col: "20 videos"}}
    - {label: vdt, method: vdt, grid: {row: V-DT, col: "20 videos"}}
    - {label: vima, method: vima, grid: {row: VIMA, col: "20 videos"}}
    - {label: "wldm 40 demos", method: wldm, data: {path: "data/${suite}-40demos", demos_per_combo: 40}, grid: {row: WL-DM, col: "40 videos"}}
    - {label: "vbet 40 demos", method: vbet, data: {path: "data/${suite}-40demos", demos_per_combo: 40}, grid: {row: V-BET, col: "40 videos"}}
    - {label: "vdt 40 demos", method: vdt, data: {path: "data/${suite}-40demos", demos_per_combo: 40}, grid: {row: V-DT, col: "40 videos"}}
    - {label: "vima 40 demos", method: vima, data: {path: "data/${suite}-40demos", demos_per_combo: 40}, grid: {row: VIMA, col: "40 videos"}}
  table5: [wldm, vip]                                              # ViP baseline (Table 5)
  table6:                     # pixel videos (Table 6, Kitchen): each demonstration's 64x64 frames, collected with the
                              # state data (same seeds); WL-DM's alpha1 rises linearly from 0 to 1e-4, alpha2 = 0.1
    - {label: "wldm pixels", method: wldm, data: {path: "data/${suite}-pixels", pixels: true}, overrides: [frames=pixels, "method.alpha1={kind: linear, start_value: 0.0, end_value: 1.0e-4, epochs: 10}", method.alpha2=0.1]}
    - {label: "vbet pixels", method: vbet, data: {path: "data/${suite}-pixels", pixels: true}, overrides: [frames=pixels]}
    - {label: "vdt pixels", method: vdt, data: {path: "data/${suite}-pixels", pixels: true}, overrides: [frames=pixels]}
    - {label: "vima pixels", method: vima, data: {path: "data/${suite}-pixels", pixels: true}, overrides: [frames=pixels]}
  table7: [vdt, wldm_vdt, vima, wldm_vima]                         # IB on other backbones (Table 7)
  table8:                                                          # alpha grid (Table 8): alpha1 x alpha2 in {0.1, 0.01, 0.001} x {0.1, 1, 10};
                                                                   # rows with `grid` also get the paper's grid layout (ordered Avg +- std)
    - {label: "wldm a1=0.1 a2=0.1", method: wldm, overrides: ["method.alpha1={kind: delayed, value: 1.0e-1, start: 10}", "method.alpha2=0.1"], grid: {row: "alpha1=0.1", col: "alpha2=0.1"}}
    - {label: "wldm a1=0.1 a2=1", method: wldm, overrides: ["method.alpha1={kind: delayed, value: 1.0e-1, start: 10}", "method.alpha2=1.0"], grid: {row: "alpha1=0.1", col: "alpha2=1"}}
    - {label: "wldm a1=0.1 a2=10", method: wldm, overrides: ["method.alpha1={kind: delayed, value: 1.0e-1, start: 10}", "method.alpha2=10.0"], grid: {row: "alpha1=0.1", col: "alpha2=10"}}
    - {label: "wldm a1=0.01 a2=0.1", method: wldm, overrides: ["method.alpha1={kind: delayed, value: 1.0e-2, start: 10}", "method.alpha2=0.1"], grid: {row: "alpha1=0.01", col: "alpha2=0.1"}}
    - {label: "wldm a1=0.01 a2=1", method: wldm, overrides: ["method.alpha1={kind: delayed, value: 1.0e-2, start: 10}", "method.alpha2=1.0"], grid: {row: "alpha1=0.01", col: "alpha2=1"}}
    - {label: "wldm a1=0.01 a2=10", method: wldm, overrides: ["method.alpha1={kind: delayed, value: 1.0e-2, start: 10}", "method.alpha2=10.0"], grid: {row: "alpha1=0.01", col: "alpha2=10"}}
    - {label: "wldm a1=0.001 a2=0.1", method: wldm, overrides: ["method.alpha1={kind: delayed, value: 1.0e-3, start: 10}", "method.alpha2=0.1"], grid: {row: "alpha1=0.001", col: "alpha2=0.1"}}
    - {label: "wldm a1=0.001 a2=1", method: wldm, overrides: ["method.alpha1={kind: delayed, value: 1.0e-3, start: 10}", "method.alpha2=1.0"], grid: {row: "alpha1=0.001", col: "alpha2=1"}}
    - {label: "wldm a1=0.001 a2=10", method: wldm, overrides: ["method.alpha1={kind: delayed, value: 1.0e-3, start: 10}", "method.alpha2=10.0"], grid: {row: "alpha1=0.001", col: "alpha2=10"}}
eval:                       # the paper's protocol
  combos: test
  videos_per_combo: 3
  runs_per_video: 10
  max_episode_steps: null    # null: the dataset's collection budget (1000 Meta-World, 500 Kitchen)
  workers: 1                 # >1: evaluate each row with a MultiSyncCollector of that many processes
  envs_per_combo: null       # env slots per combination (null: one per video)
  bins: [argmax, sampled]    # how the policy picks its action bin, each evaluated; the first is the headline
                             # (argmax; sampled: C-BeT's Categorical(logits).sample(), seeded by the episode)
validation:                 # test-free model selection: each row also evaluated on the *training* combinations
  enabled: false            # (e.g. to choose Table 8's alphas without looking at the held-out ones)
  videos_per_combo: 3        # 3 x 4 runs of each of the 17 training combinations (204 episodes)
  runs_per_video: 4
floor:                      # the dataset's imitation floor (`wldm floor`: state-only BC told the order), trained once
  enabled: false            # per seed and run on the training combinations; the table and its JSON ("floor") report it
  settings: null            # `wldm floor` settings (FloorConfig, docs/data.md) but the seed, e.g. {steps: 23020,
                            # batch_size: 64}; null: its defaults (20,000 x 512 at lr 1e-3, 1 x 4 runs per combination)
quick:                      # --quick: the paper's evaluation protocol, fewer epochs of a smaller model
  train: [epochs=3, model.hidden=64, model.layers=3, model.heads=4]
  eval: {videos_per_combo: 3, runs_per_video: 10}  # evaluation is ~20 s per 42 episodes here: the paper's 210
