# An exploratory grid beside the paper's tables: `wldm reproduce standardise [--suite ...] [--quick]`.
standardise:                # Meta-World (`--suite metaworld`): observations and state video frames standardised by the
                            # training split's statistics (model.standardise_obs, experiment=mw's default; table1's rows,
                            # shared) against raw (C-BeT's): raw, the button moves its two state dims by 0.06 where the
                            # door's angle moves by 1.5 (results/notes/metaworld-cbet-decoder.md, "State scales")
  - {label: vbet, method: vbet, grid: {row: V-BET, col: standardised}}
  - {label: "vbet standardise_obs=false", method: vbet, overrides: [model.standardise_obs=false], grid: {row: V-BET, col: raw}}
  - {label: wldm, method: wldm, grid: {row: WL-DM, col: standardised}}
  - {label: "wldm standardise_obs=false", method: wldm, overrides: [model.standardise_obs=false], grid: {row: WL-DM, col: raw}}
