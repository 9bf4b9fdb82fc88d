# Gain sensitivity on the planar A→F scenario (000 §VII): null-space gain K_v x FIRAS gain η.
#
# The PA10 half is gain_sensitivity_pa10.yaml: a study's modes apply to every variant, and the
# two robots are compared in different modes (here the seed 000 pair single / multi preview).
#
# Keys. K_v is controller.kv: planar_af.yaml's modes: entries set only preview_time_s,
# preview_count and weights, so every mode inherits controller.kv (scenario.py _parse_controller
# takes a mode's key only where the mode sets it). η is potential.gain: the FIRAS gain of the
# potential spaces (000 eq.22), which enters the AMSIP S = E + U that the GA maximises, and the
# potential mode's repulsion (U is part of S, so AMSIP values are comparable only at one η).
# planar_af's K_v = 0.5 and η = 0.1 are chosen from this study (docs/SCENARIOS.md).
name: gain_sensitivity_planar
description: >-
  planar_af (the 60° pocket from elbow branch 0, intermediate links checked: the member of
  seed000_af_family on which seed 000's outcome holds), single preview (t̂ = 10 s) and three
  previews (t̂ = 5 s, k = 0.30/0.65/0.05): K_v (controller.kv) in {0.25, 0.5, 1, 2, 4} 1/s x η
  (potential.gain) in {0.01, 0.1, 1}, 3 seeds.
scenarios:
  - {name: planar_af, scenario: planar_af}
modes:
  - single_preview
  - multi_preview
seeds: [0, 1, 2]
grid:
  controller.kv: [0.25, 0.5, 1.0, 2.0, 4.0]
  potential.gain: [0.01, 0.1, 1.0]
comparisons:
  - {first: multi_preview, second: single_preview, metric: amsip_mean}
  - {first: multi_preview, second: single_preview, metric: min_clearance}
