# An exploratory grid beside the paper's tables: `wldm reproduce task_frames [--suite ...] [--quick]`.
task_frames:                # the video told the order: each frame the one-hot of its step's task (frames=task, an oracle
                            # video of the order and its segments, no states) against the demonstration's states (table1's
                            # rows, shared). The state-only floor is told the order and gains from samples where V-BET does
                            # not (Kitchen: 2.80 against 2.36 at 2.9 M samples); this separates the video from the trunk
  - {label: vbet, method: vbet, grid: {row: V-BET, col: "state video"}}
  - {label: "vbet frames=task", method: vbet, overrides: [frames=task], grid: {row: V-BET, col: "task frames"}}
  - {label: wldm, method: wldm, grid: {row: WL-DM, col: "state video"}}
  - {label: "wldm frames=task", method: wldm, overrides: [frames=task], grid: {row: WL-DM, col: "task frames"}}
