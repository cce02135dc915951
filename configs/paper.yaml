# The paper's published numbers (Watch-Less-Do-More, ../shared/paper): ordered success count of 4 tasks on the
# held-out combinations, per combination and the Avg ± std over them. `wldm report` sets them beside ours.
metaworld:
  table1:
    combos: [ODWB, DOBW, DBWO, WBOD, BDOW, BDWO, BWDO]
    rows:
      wldm: {name: WL-DM, per_combo: [3.33, 2.00, 2.00, 2.00, 2.67, 2.00, 4.00], avg: 2.57, std: 0.90}
      vbet: {name: V-BET, per_combo: [1.87, 2.00, 0.73, 1.33, 0.33, 0.00, 1.97], avg: 1.18, std: 0.85}
      vdt: {name: V-DT, per_combo: [1.33, 2.13, 1.23, 1.93, 0.37, 0.83, 0.83], avg: 1.24, std: 0.86}
      vima: {name: VIMA, per_combo: [1.80, 1.00, 0.37, 0.37, 1.17, 0.57, 0.83], avg: 0.87, std: 0.84}
  table2:
    combos: [ODWB, DOBW, DBWO, WBOD, BDOW, BDWO, BWDO]
    rows:
      wldm: {name: WL-DM, per_combo: [3.33, 2.00, 2.00, 2.00, 2.67, 2.00, 4.00], avg: 2.57, std: 0.90}
      wldm_no_mi_plus: {name: "WL-DM w/o MI+", per_combo: [1.00, 2.00, 1.83, 1.67, 1.67, 1.67, 2.00], avg: 1.69, std: 0.46}
      wldm_no_mi_minus: {name: "WL-DM w/o MI-", per_combo: [2.00, 2.00, 2.00, 2.00, 1.67, 2.00, 3.33], avg: 2.14, std: 0.64}
      wldm_state_prior: {name: "WL-DM w ∅", per_combo: [2.00, 2.13, 1.93, 2.00, 2.00, 1.33, 2.00], avg: 1.91, std: 0.37}
  table7:  # (Appendix D.5 gives only the Avg ± std; ``against``: the row a difference is taken to, its base)
    combos: [ODWB, DOBW, DBWO, WBOD, BDOW, BDWO, BWDO]
    rows:
      vdt: {name: V-DT, avg: 1.24, std: 0.86}
      wldm_vdt: {name: WL-DM+V-DT, avg: 1.72, std: 0.68, against: vdt}
      vima: {name: VIMA, avg: 0.87, std: 0.84}
      wldm_vima: {name: WL-DM+VIMA, avg: 1.84, std: 0.84, against: vima}
kitchen:
  table1:
    combos: [MBTH, MBLS, MBTL, KBTH, MTLH, KBLS, KBTS]
    rows:
      wldm: {name: WL-DM, per_combo: [2.30, 2.57, 2.37, 2.10, 1.83, 1.97, 3.17], avg: 2.33, std: 0.78}
      vbet: {name: V-BET, per_combo: [1.37, 2.47, 0.83, 2.27, 1.73, 1.80, 3.10], avg: 1.94, std: 1.06}
      vdt: {name: V-DT, per_combo: [1.00, 2.33, 1.70, 1.33, 1.47, 1.70, 2.10], avg: 1.66, std: 0.79}
      vima: {name: VIMA, per_combo: [0.77, 0.50, 0.50, 1.27, 0.20, 1.67, 1.70], avg: 0.94, std: 0.85}
