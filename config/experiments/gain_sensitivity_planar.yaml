# Gain sensitivity on the planar A→F scenario (000 §VII): null-space gain K_v x FIRAS gain η.
#
# The PA10 half is gain_sensitivity_pa10.yaml: a study's modes apply to every variant, and the
# two robots are compared in different modes (here the seed 000 pair single / multi preview).
#
# Keys. K_v is controller.kv: planar_af.yaml's modes: entries set only preview_time_s,
# preview_count and weights, so every mode inherits controller.kv (scenario.py _parse_controller
# takes a mode's key only where the mode sets it). η is potential.gain: the FIRAS gain of the
# potential spaces (000 eq.22), which enters the AMSIP S = E + U that the GA maximises, and the
# potential mode's repulsion. Verified by runs (multi_preview, seed 0, first 10 s): mean AMSIP
# 3.343 at controller.kv = 0.25, 3.455 at 4 (tracking RMS 0.04 mm vs 6.3 mm); 3.260 at
# potential.gain = 0.01 and -27.3 at 1 (U is part of S, so AMSIP values are comparable only at one η).
name: gain_sensitivity_planar
description: >-
  planar_af from its elbow branch 0 (both branches are in seed000_af_family), single preview (t̂ = 10 s) and three previews (t̂ = 5 s,
  k = 0.30/0.65/0.05): K_v (controller.kv) in {0.25, 0.5, 1, 2, 4} 1/s x η (potential.gain) in
  {0.01, 0.1, 1} x the hand link checked short of 0.15 m or not at all (the seeds' intermediate
  links only), 3 seeds.
scenarios:
  - {name: planar_af_b0, scenario: planar_af, set: {initial.branch: 0}}
modes:
  - single_preview
  - multi_preview
seeds: [0, 1, 2]
grid:
  controller.kv: [0.25, 0.5, 1.0, 2.0, 4.0]
  potential.gain: [0.01, 0.1, 1.0]
  robot.tip_allowance_m: [0.15, 1.0]   # hand link checked short of 0.15 m / intermediate links only (the seeds')
comparisons:
  - {first: multi_preview, second: single_preview, metric: amsip_mean}
  - {first: multi_preview, second: single_preview, metric: min_clearance}
