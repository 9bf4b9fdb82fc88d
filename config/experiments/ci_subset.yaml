# A fast study for CI and for trying the runner: seed 000 §VII (planar_af) from both elbow branches
# of the initial (60°, 240°), local vs single preview, two seeds, the first 15 s of the 50 s path
# (through the trap corner B at t = 10 s). 8 runs; well under a minute on 2 cores.
name: ci_subset
description: >-
  planar_af from both elbow branches of the initial redundancy (60°, 240°), local control against
  the single preview (t̂ = 10 s), seeds 0 and 1, first 15 s of the A→F path (past corner B).
scenarios:
  - name: branch_1
    scenario: planar_af
    set:
      initial.branch: 1
  - name: branch_0
    scenario: planar_af
    set:
      initial.branch: 0
modes:
  - local
  - single_preview
seeds: [0, 1]
comparisons:
  - {first: single_preview, second: local, metric: amsip_mean}
duration_s: 15.0
