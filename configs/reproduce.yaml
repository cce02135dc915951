# `wldm reproduce table1 --suite metaworld|kitchen [--quick]`: collect (if needed), train, evaluate, tabulate.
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
  decoder_state:              # the decoders read s_t beside h_v, f_theta(a | s_t, h_v) (the paper's Eq. 1), against h_v alone
                              # (the first two rows are table1's)
    - wldm
    - vbet
    - {label: "wldm decoder_state", method: wldm, overrides: [model.decoder_state=true]}
    - {label: "vbet decoder_state", method: vbet, overrides: [model.decoder_state=true]}
  kitchen_alpha1:             # WL-DM's alpha1 on Kitchen (constant, alpha2 = 0.1; `--suite kitchen`), from none (w/o MI-)
                              # through the suite's (1.7e-4: the paper's 1e-2 averaged over h_v's 60 dimensions) to the
                              # paper's 1e-2 summed: choose it with validation.enabled=true, on the training combinations
    - wldm_no_mi_minus
    - wldm
    - {label: "wldm a1=1e-3", method: wldm, overrides: [method.alpha1=1.0e-3]}
    - {label: "wldm a1=3e-3", method: wldm, overrides: [method.alpha1=3.0e-3]}
    - {label: "wldm a1=1e-2", method: wldm, overrides: [method.alpha1=1.0e-2]}
  per_video:                  # batches of groups of windows.per_video windows of one demonstration (default 4: each video
                              # encoded once) against C-BeT's independent windows (1); the first two rows are table1's
    - wldm
    - vbet
    - {label: "wldm per_video=1", method: wldm, overrides: [windows.per_video=1]}
    - {label: "vbet per_video=1", method: vbet, overrides: [windows.per_video=1]}
  lr_schedule:                # a constant learning rate (C-BeT's; Meta-World's default) against one annealed to 0 by a
                              # cosine over the run's steps (Kitchen's default); explicit on every row, so on either suite
                              # the row of its default schedule shares table1's run. V-BET first: it trains fastest
    - {label: "vbet lr=constant", method: vbet, overrides: [lr_schedule=constant], grid: {row: V-BET, col: constant}}
    - {label: "vbet lr=cosine", method: vbet, overrides: [lr_schedule=cosine], grid: {row: V-BET, col: cosine}}
    - {label: "wldm lr=constant", method: wldm, overrides: [lr_schedule=constant], grid: {row: WL-DM, col: constant}}
    - {label: "wldm lr=cosine", method: wldm, overrides: [lr_schedule=cosine], grid: {row: WL-DM, col: cosine}}
  kitchen_budget:             # the sample budget on Kitchen (`--suite kitchen`): the paper's 10 epochs at batch 64 (1.5 M
                              # samples; table1's rows, shared) against 2x and 4x the epochs, each on its own cosine; the
                              # state-only floor reaches 3.2 of 4 at 10 M samples and 2.05 at 1.5 M. V-BET first: it trains fastest
    - {label: vbet, method: vbet, grid: {row: V-BET, col: "10 epochs"}}
    - {label: "vbet epochs=20", method: vbet, overrides: [epochs=20], grid: {row: V-BET, col: "20 epochs"}}
    - {label: "vbet epochs=40", method: vbet, overrides: [epochs=40], grid: {row: V-BET, col: "40 epochs"}}
    - {label: wldm, method: wldm, grid: {row: WL-DM, col: "10 epochs"}}
    - {label: "wldm epochs=20", method: wldm, overrides: [epochs=20], grid: {row: WL-DM, col: "20 epochs"}}
  kitchen_width:              # the model's width on Kitchen (`--suite kitchen`, full profile: --quick sets its own width):
                              # the paper's 3 x 3 x 60 (table1's rows, shared) against 3 x 3 x 120. At the paper's budget
                              # twice the steps lift the state-only floor (2.05 to 2.80) but not V-BET (2.34 to 2.36)
    - {label: vbet, method: vbet, grid: {row: V-BET, col: "hidden 60"}}
    - {label: "vbet hidden=120", method: vbet, overrides: [model.hidden=120], grid: {row: V-BET, col: "hidden 120"}}
    - {label: wldm, method: wldm, grid: {row: WL-DM, col: "hidden 60"}}
    - {label: "wldm hidden=120", method: wldm, overrides: [model.hidden=120], grid: {row: WL-DM, col: "hidden 120"}}
  kitchen_window:             # the training (and acting) window on Kitchen (`--suite kitchen`): the paper's 20 steps
                              # (table1's row, shared) against C-BeT's Kitchen window of 10 (train_kitchen_future_cond.yaml)
                              # and the floor's 4 (the state-only MLP that reaches 2.8 of 4 where V-BET stays at 2.3), 40 and 60;
                              # BC at every position gives a W-step window 64 x W labels per batch: `positions=20` keeps 20
    - {label: vbet, method: vbet, grid: {row: V-BET, col: "window 20"}}
    - {label: "vbet window=10", method: vbet, overrides: [windows.window=10], grid: {row: V-BET, col: "window 10"}}
    - {label: "vbet window=4", method: vbet, overrides: [windows.window=4], grid: {row: V-BET, col: "window 4"}}
    - {label: "vbet window=40", method: vbet, overrides: [windows.window=40], grid: {row: V-BET, col: "window 40"}}
    - {label: "vbet window=60", method: vbet, overrides: [windows.window=60], grid: {row: V-BET, col: "window 60"}}
    - {label: "vbet window=40 positions=20", method: vbet, overrides: [windows.window=40, method.positions=20],
       grid: {row: V-BET, col: "window 40, BC at its last 20"}}   # window 20's BC labels per batch, 40 steps of history
    - {label: wldm, method: wldm, grid: {row: WL-DM, col: "window 20"}}
    - {label: "wldm window=40", method: wldm, overrides: [windows.window=40], grid: {row: WL-DM, col: "window 40"}}
  standardise:                # Meta-World (`--suite metaworld`): observations and state video frames standardised by the
                              # training split's statistics (model.standardise_obs, experiment=mw's default; table1's rows,
                              # shared) against raw (C-BeT's): raw, the button moves its two state dims by 0.06 where the
                              # door's angle moves by 1.5 (bench/state_scales.py)
    - {label: vbet, method: vbet, grid: {row: V-BET, col: standardised}}
    - {label: "vbet standardise_obs=false", method: vbet, overrides: [model.standardise_obs=false], grid: {row: V-BET, col: raw}}
    - {label: wldm, method: wldm, grid: {row: WL-DM, col: standardised}}
    - {label: "wldm standardise_obs=false", method: wldm, overrides: [model.standardise_obs=false], grid: {row: WL-DM, col: raw}}
  kitchen_standardise:        # Kitchen (`--suite kitchen`): observations and state video frames raw (C-BeT's and Kitchen's
                              # default: table1's rows, shared) against standardised by the training split's statistics
                              # (model.standardise_obs, Meta-World's default since it lifted V-BET there); the state-only
                              # floor standardises, and V-BET was last tried standardised on data v1, where nothing imitated
    - {label: vbet, method: vbet, grid: {row: V-BET, col: raw}}
    - {label: "vbet standardise_obs=true", method: vbet, overrides: [model.standardise_obs=true], grid: {row: V-BET, col: standardised}}
    - {label: wldm, method: wldm, grid: {row: WL-DM, col: raw}}
    - {label: "wldm standardise_obs=true", method: wldm, overrides: [model.standardise_obs=true], grid: {row: WL-DM, col: standardised}}
  task_frames:                # the video told the order: each frame the one-hot of its step's task (frames=task, an oracle
                              # video of the order and its segments, no states) against the demonstration's states (table1's
                              # rows, shared). The state-only floor is told the order and gains from samples where V-BET does
                              # not (Kitchen: 2.80 against 2.36 at 2.9 M samples); this separates the video from the trunk
    - {label: vbet, method: vbet, grid: {row: V-BET, col: "state video"}}
    - {label: "vbet frames=task", method: vbet, overrides: [frames=task], grid: {row: V-BET, col: "task frames"}}
    - {label: wldm, method: wldm, grid: {row: WL-DM, col: "state video"}}
    - {label: "wldm frames=task", method: wldm, overrides: [frames=task], grid: {row: WL-DM, col: "task frames"}}
  told_order_budget:          # the sample budget on Kitchen (`--suite kitchen`) for V-BET told the order (task_frames' video):
                              # 10 epochs (task_frames' run, shared) against 20, each on its own cosine. Told the order, the
                              # state-only floor gains 0.75 from 2x the epochs; V-BET on its state video gains 0.02
    - {label: "vbet frames=task", method: vbet, overrides: [frames=task], grid: {row: "V-BET told the order", col: "10 epochs"}}
    - {label: "vbet frames=task epochs=20", method: vbet, overrides: [frames=task, epochs=20],
       grid: {row: "V-BET told the order", col: "20 epochs"}}
  vdt_action_dropout:         # V-DT's past-action tokens hidden in training (method.trunk.action_dropout): at 0
                              # (table1's row, shared) it copies a_{t-1} and completes nothing at C-BeT's offset scale;
                              # at 1 it never sees an action (the control: the DT layout, V-BET's information)
    - {label: vdt, method: vdt, grid: {row: V-DT, col: "0"}}
    - {label: "vdt action_dropout=0.25", method: vdt, overrides: [method.trunk.action_dropout=0.25], grid: {row: V-DT, col: "0.25"}}
    - {label: "vdt action_dropout=0.5", method: vdt, overrides: [method.trunk.action_dropout=0.5], grid: {row: V-DT, col: "0.5"}}
    - {label: "vdt action_dropout=0.75", method: vdt, overrides: [method.trunk.action_dropout=0.75], grid: {row: V-DT, col: "0.75"}}
    - {label: "vdt action_dropout=1.0", method: vdt, overrides: [method.trunk.action_dropout=1.0], grid: {row: V-DT, col: "1 (no actions)"}}
  vdt_past_actions:           # V-DT on clean labels (expert.clean_labels=true data) reading, as its action history, the
                              # labels or what the expert executed (the actions that led to the window's states)
    - {label: vdt, method: vdt, grid: {row: V-DT, col: labels}}
    - {label: "vdt past_actions=executed", method: vdt, overrides: [+method.past_actions=executed], grid: {row: V-DT, col: executed}}
    - {label: "vdt past_actions=executed history_dropout=0.5", method: vdt, overrides: [+method.past_actions=executed, method.trunk.history_dropout=0.5], grid: {row: "V-DT, half the windows without history", col: executed}}
  vdt_history_dropout:        # V-DT on the default (executed) labels with its whole action history hidden in a share of
                              # the training windows (method.trunk.history_dropout, past-motion dropout)
    - {label: vdt, method: vdt, grid: {row: V-DT, col: "0"}}
    - {label: "vdt history_dropout=0.5", method: vdt, overrides: [method.trunk.history_dropout=0.5], grid: {row: V-DT, col: "0.5"}}
  vdt_offset_scale:           # V-DT under a lighter weight of C-BeT's offset loss (method.offset_loss_scale, 1000 for every
                              # method): the weight that rewards copying the previous action's offset
    - {label: vdt, method: vdt, grid: {row: V-DT, col: "1000"}}
    - {label: "vdt offset_loss_scale=100", method: vdt, overrides: [method.offset_loss_scale=100.0], grid: {row: V-DT, col: "100"}}
  vdt_action_noise:           # V-DT's visible past actions blurred in training by Gaussian noise of this std
                              # (method.trunk.action_noise; Meta-World's actions spread 0.5-0.8 per dimension, 0.15 from
                              # one step to the next): the tokens always carry the action, as in a rollout, only coarsely
    - {label: vdt, method: vdt, grid: {row: V-DT, col: "0"}}
    - {label: "vdt action_noise=0.1", method: vdt, overrides: [method.trunk.action_noise=0.1], grid: {row: V-DT, col: "0.1"}}
    - {label: "vdt action_noise=0.3", method: vdt, overrides: [method.trunk.action_noise=0.3], grid: {row: V-DT, col: "0.3"}}
    - {label: "vdt action_noise=1.0", method: vdt, overrides: [method.trunk.action_noise=1.0], grid: {row: V-DT, col: "1.0"}}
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
