# `make run` / `wldm quickstart`: the small embedded default job.
# For now: run the scripted expert on held-out orders through a TorchRL Collector
# and print the ordered success counts.
defaults:
  - env: metaworld
  - _self_
combos: [ODWB, DOBW, DBWO, WBOD]
seed: 0
parallel: true     # one ParallelEnv worker per combination
