# Gain sensitivity on the PA10 curved path (002 §V-B): null-space gain K_v x FIRAS gain η.
#
# The planar half is gain_sensitivity_planar.yaml (a study's modes apply to every variant; the
# PA10 is compared in multi_preview vs predictive1, the seeds 001/002 pair).
#
# Keys. K_v is controller.kv: pa10_curve.yaml's modes: entries set only preview_time_s,
# preview_count and weights, so every mode inherits controller.kv (scenario.py _parse_controller).
# η is potential.gain (FIRAS gain in S = E + U; AMSIP values are comparable only at one η).
# The PA10 scenarios' K_v = 2 and η = 0.01 are chosen from this study (docs/SCENARIOS.md); the
# overrides of the grid replace them in every run here.
name: gain_sensitivity_pa10
description: >-
  pa10_curve, multi_preview and predictive1 (t̂ = 0.6 s, k = 0.1/0.2/0.7, 002 §VI):
  K_v (controller.kv) in {0.25, 0.5, 1, 2, 4} 1/s x η (potential.gain) in {0.01, 0.1, 1}, 4 seeds.
scenarios:
  - {name: pa10_curve, scenario: pa10_curve}
modes:
  - multi_preview
  - predictive1
seeds: [0, 1, 2, 3]
grid:
  controller.kv: [0.25, 0.5, 1.0, 2.0, 4.0]
  potential.gain: [0.01, 0.1, 1.0]
comparisons:
  - {first: predictive1, second: multi_preview, metric: amsip_mean}
