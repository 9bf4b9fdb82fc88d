# Seeds 001/002 on the PA10: predictive control (predictive1, predictive2) against the
# multi-preview controller, straight (001/002 §V) and curved (002 §V-B) hand paths, 20 s,
# 15 runs each as in the seeds (the GA is random; AMSIP averaged over 15 runs).
#
# Each predictive mode runs in the three prediction forms of modes.<mode>.prediction_form
# (how the predictive modes read the predicted joint angles q̂(t_i*); controller_types.py
# PREDICTION_FORMS): explicit, implicit (the default) and task. The preview time and weights
# are the scenarios' own modes: entries (t̂ = 0.6 s, k = 0.1/0.2/0.7, 002 §VI).
name: seed001_002_pa10
description: >-
  pa10_straight and pa10_curve, multi_preview vs predictive1 / predictive2 in the explicit,
  implicit and task prediction forms, seeds 0..14; mean AMSIP of each predictive label against
  multi_preview over the same seeds.
scenarios:
  - {name: pa10_straight, scenario: pa10_straight}
  - {name: pa10_curve, scenario: pa10_curve}
modes:
  - multi_preview
  - {label: predictive1_explicit, mode: predictive1, set: {modes.predictive1.prediction_form: explicit}}
  - {label: predictive1_implicit, mode: predictive1, set: {modes.predictive1.prediction_form: implicit}}
  - {label: predictive1_task, mode: predictive1, set: {modes.predictive1.prediction_form: task}}
  - {label: predictive2_explicit, mode: predictive2, set: {modes.predictive2.prediction_form: explicit}}
  - {label: predictive2_implicit, mode: predictive2, set: {modes.predictive2.prediction_form: implicit}}
  - {label: predictive2_task, mode: predictive2, set: {modes.predictive2.prediction_form: task}}
seeds: {start: 0, count: 15}
comparisons:
  - {first: predictive1_explicit, second: multi_preview, metric: amsip_mean}
  - {first: predictive1_implicit, second: multi_preview, metric: amsip_mean}
  - {first: predictive1_task, second: multi_preview, metric: amsip_mean}
  - {first: predictive2_explicit, second: multi_preview, metric: amsip_mean}
  - {first: predictive2_implicit, second: multi_preview, metric: amsip_mean}
  - {first: predictive2_task, second: multi_preview, metric: amsip_mean}
