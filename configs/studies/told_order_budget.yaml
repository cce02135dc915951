# An exploratory grid beside the paper's tables: `wldm reproduce told_order_budget [--suite ...] [--quick]`.
told_order_budget:          # the sample budget on Kitchen (`--suite kitchen`) for V-BET told the order (task_frames' video):
                            # 10 epochs (task_frames' run, shared) against 20, each on its own cosine. Told the order, the
                            # state-only floor gains 0.75 from 2x the epochs; V-BET on its state video gains 0.02
  - {label: "vbet frames=task", method: vbet, overrides: [frames=task], grid: {row: "V-BET told the order", col: "10 epochs"}}
  - {label: "vbet frames=task epochs=20", method: vbet, overrides: [frames=task, epochs=20],
     grid: {row: "V-BET told the order", col: "20 epochs"}}
