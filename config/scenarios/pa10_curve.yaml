# Seeds 001/002 §V–VI, curved trajectory (002 Fig.12): as pa10_straight.yaml (PA10, h = 0.03 s,
# p = 3, t̂ = 0.6 s (001: 1.2 s), k = (0.1, 0.2, 0.7), 20 s) but the tool draws a circular arc.
#
# Scene (our design): the same table (top z = 0.30 m) and the same two posts beside the robot
# (y = ∓0.46 m, x = 0.06 m). The arc lies on the table top: centre (0.20, 0, 0.30) m, radius 0.30 m,
# polar angle −60° → +60° about +z (from (0.35, −0.26) through (0.50, 0) to (0.35, 0.26)),
# 0.628 m at 0.031 m/s, tool pointing down. As on the straight line, the −y post spoils the
# elbow-towards-−y optimum (ψ > 0) at the start and the +y post the ψ < 0 optimum at the end: the
# best configuration jumps from ψ ≈ −78° (t = 8 s) to ψ ≈ +83° (t = 10 s).
#
# Feasibility (Pa10ArmAngleIK, 360 ψ x 8 branches at 101 times, joint limits + clearance > 0):
# IK-feasible ψ ∈ [−104°, 104°] throughout; collision-free ψ [−90°, 76°] at t = 0, [−96°, 96°] at
# t = 10 s, [−76°, 90°] at t = 20 s, never fewer than 150 / 360 ψ cells (t = 4.6 s); every free
# (ψ, branch) at t = 0 has a free continuation to the end within the joint speed limits. Initial
# ψ = −70°, branch 1: links 0.10 m clear.
name: pa10_curve
description: >-
  PA10 circular arc on a table top (centre (0.20, 0, 0.30) m, radius 0.30 m, −60° → +60°) in 20 s,
  tool pointing down; posts at y = ∓0.46 m make the elbow switch sides near t = 10 s. ≥ 150 / 360
  collision-free arm angles at every time.
robot:
  name: pa10
  link_radius_m: 0.06
initial:
  arm_angle_deg: -70.0    # elbow towards +y, away from the −y post
  branch: 1
trajectory:
  approach: [0.0, 0.0, -1.0]
  segments:
    - type: arc
      center_m: [0.20, 0.0, 0.30]
      radius_m: 0.30
      normal: [0.0, 0.0, 1.0]          # counter-clockwise seen from above
      reference_axis: [1.0, 0.0, 0.0]  # θ = 0 along +x: the arc's midpoint (0.50, 0, 0.30)
      start_angle_deg: -60.0
      end_angle_deg: 60.0
      duration_s: 20.0
world:
  working_object:
    - {type: box, center_m: [0.55, 0.0, 0.05], half_extents_m: [0.25, 0.60, 0.25]}   # table, top at z = 0.30
  obstacles:
    - {type: cylinder, center_m: [0.06, -0.46, 0.45], radius_m: 0.04, half_length_m: 0.45, name: post_right}
    - {type: cylinder, center_m: [0.06, 0.46, 0.45], radius_m: 0.04, half_length_m: 0.45, name: post_left}
camera:
  # Follows the tool; 0.6 m half-extent: the table and the −y post are in view from t = 0, the +y
  # post once the tool is past y ≈ −0.18 m. Previews reach 1.8 s (0.057 m) ahead, always in view.
  shape: box
  half_extents_m: [0.6, 0.6, 0.6]
  offset_m: [0.0, 0.0, 0.0]
  noise_std_m: 0.0
  seed: 0
potential:
  gain: 1.0e-2                 # FIRAS η, chosen by gain_sensitivity_pa10 (docs/SCENARIOS.md: with K_v = 2 both multi_preview and predictive1 clear by >= 0.056 m)
  influence_distance_m: 0.10   # ρ₀
simulation:
  step_s: 0.03                 # 001/002: Runge–Kutta, h = 0.03 s
  actuator_time_constant_s: 0.0
  # duration_s defaults to the trajectory duration (20 s)
controller:
  kp: 2.0
  kv: 2.0                      # K_v 1/s, chosen by gain_sensitivity_pa10 (K_v = 0.25 collides, 0.5 leaves 0.014-0.033 m, >= 2 both modes 0.056-0.060 m)
  damping: 0.01
  preview_time_s: 0.6          # 002 (001: 1.2 s)
  preview_count: 3
  weights: [0.1, 0.2, 0.7]     # 002 §VI
  redundancy_joints: [0, 1]    # q1, q2 (001 eq.8, 002 §VI)
planner:
  population_size: 64
  generations_per_period: 1
  mutation_rate: 0.2
  mutation_scale: 0.2
  crossover_rate: 0.8
  niche_radius: 0.35
  peak_count: 4
  seed_offset: 0
modes:
  local: {}
  potential: {}
  single_preview: {preview_time_s: 1.8, preview_count: 1, weights: [1.0]}
  multi_preview: {preview_time_s: 0.6, preview_count: 3, weights: [0.1, 0.2, 0.7]}
  # prediction_form: how q-hat(t_i*) is read (docs/PREDICTIVE.md): implicit (default, stable
  # for every kv), explicit (the seeds' backward differences, unstable above a kv limit) or task
  predictive1: {preview_time_s: 0.6, preview_count: 3, weights: [0.1, 0.2, 0.7], prediction_form: implicit}
  predictive2: {preview_time_s: 0.6, preview_count: 3, weights: [0.1, 0.2, 0.7], prediction_form: implicit}
  path_planning: {preview_time_s: 0.6, preview_count: 3, weights: [0.1, 0.2, 0.7]}
