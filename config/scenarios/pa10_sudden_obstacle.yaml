# Like pa10_straight.yaml (same robot, line, table, posts, camera and controller), plus an obstacle
# that appears suddenly (000 §I, 001 §1: "an obstacle appearing suddenly in the scene").
#
# In pa10_straight the best configuration switches to the elbow-towards-−y side (ψ ≈ +78°..+83°)
# from t ≈ 10 s on. Here a ball (radius 0.08 m) appears at t = 8 s exactly where that elbow and
# forearm would pass, at (0.36, −0.22, 0.47) m, inside the camera window (0.6 m half-extent around
# the tool at (0.50, −0.06, 0.30)): the planned switch is suddenly wrong and the arm has to settle
# between the two spoiled sides (the optimum becomes ψ ≈ −45° at t = 12–16 s, +41° at t = 18–20 s).
#
# Feasibility (Pa10ArmAngleIK, 360 ψ x 8 branches at 101 times): after t = 8 s the ball blocks
# ψ ≥ 27° at t = 8 s shrinking to ψ ∈ [55°, 94°] at t = 20 s; collision-free ψ [−93°, 26°] at
# t = 8 s, [−54°, 54°] at t = 20 s, never fewer than 109 / 360 ψ cells (t = 15.6 s); every free
# (ψ, branch) at t = 0 still has a free continuation to the end within the joint speed limits. The
# ball appears clear of the arm as long as the elbow is still on the +y side (ψ < 27°) at t = 8 s,
# where the optimum of pa10_straight is (ψ ≈ −78°).
name: pa10_sudden_obstacle
description: >-
  pa10_straight plus a ball (r = 0.08 m) appearing at t = 8 s at (0.36, −0.22, 0.47) m, where the
  elbow would pass after switching sides; ≥ 109 / 360 collision-free arm angles at every time.
robot:
  name: pa10
  link_radius_m: 0.06
initial:
  arm_angle_deg: -70.0    # elbow towards +y, away from the −y post
  branch: 1
trajectory:
  approach: [0.0, 0.0, -1.0]
  segments:
    - {type: line, start_m: [0.50, -0.30, 0.30], end_m: [0.50, 0.30, 0.30], duration_s: 20.0}
world:
  working_object:
    - {type: box, center_m: [0.55, 0.0, 0.05], half_extents_m: [0.25, 0.60, 0.25]}   # table, top at z = 0.30
  obstacles:
    - {type: cylinder, center_m: [0.06, -0.46, 0.45], radius_m: 0.04, half_length_m: 0.45, name: post_right}
    - {type: cylinder, center_m: [0.06, 0.46, 0.45], radius_m: 0.04, half_length_m: 0.45, name: post_left}
    - {type: sphere, center_m: [0.36, -0.22, 0.47], radius_m: 0.08, appear_time_s: 8.0, velocity_m_s: [0.0, 0.0, 0.0], name: sudden_ball}
camera:
  # Follows the tool; 0.6 m half-extent: the table and the −y post are in view from t = 0, the +y
  # post from t ≈ 2.7 s. Previews reach 1.8 s (0.054 m) ahead, always in view.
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
