# An exploratory grid beside the paper's tables: `wldm reproduce per_video [--suite ...] [--quick]`.
per_video:                  # batches of groups of windows.per_video windows of one demonstration (default 4: each video
                            # encoded once) against C-BeT's independent windows (1); the first two rows are table1's
  - wldm
  - vbet
  - {label: "wldm per_video=1", method: wldm, overrides: [windows.per_video=1]}
  - {label: "vbet per_video=1", method: vbet, overrides: [windows.per_video=1]}
