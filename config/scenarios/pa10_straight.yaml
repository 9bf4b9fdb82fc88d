# Seeds 001/002 §V–VI: PA10-7C, 5-D hand task (position + approach), 2 redundant DoF (q1, q2),
# Runge–Kutta with h = 0.03 s, p = 3 previews 0.6 s apart (002; 001 used 1.2 s:
# --set controller.preview_time_s=1.2), k = (0.1, 0.2, 0.7) (002 §VI), straight trajectory, 20 s.
#
# Scene (our design; the seeds' scene is only pictured): the tool, pointing straight down
# (approach −z), draws a 0.60 m line across the top of a work table in front of the robot, at
# 0.03 m/s; the table top is the working surface (z = 0.30 m, the path lies on it, gap 0). Two
# vertical posts stand beside the robot, one on each side (y = ∓0.46 m, x = 0.06 m). With the wrist
# at z = 0.46 m, above the shoulder (0.317 m), the AMSIP optimum has the elbow out to one side
# (arm angle ψ ≈ ±75°, away from the S2 limit). The post on the −y side spoils the ψ > 0 (elbow
# towards −y) side at the start and the post on the +y side spoils ψ < 0 at the end, so the best
# configuration switches sides near t = 10 s (ψ ≈ −78° at t = 8 s, +83° at t = 10 s): the elbow
# has to swing over the top (ψ ≈ 0) in time, which is where previewing / predicting pays.
#
# Feasibility (Pa10ArmAngleIK, 360 ψ x 8 branches at 101 times, joint limits + clearance of the
# intermediate links > 0): IK-feasible ψ ∈ [−106°, 106°] throughout; collision-free ψ intervals
# [−90°, 54°] at t = 0, [−96°, 96°] at t = 10 s, [−54°, 90°] at t = 20 s, never fewer than
# 145 / 360 ψ cells; with the joint speed limits (robots.py) every free (ψ, branch) at t = 0 has a
# free continuation to t = 20 s. Initial ψ = −70°, branch 1 (σ2 > 0, σ4 > 0, σ6 < 0): within the
# limits, links 0.087 m clear of everything.
name: pa10_straight
description: >-
  PA10 straight line (0.50, −0.30, 0.30) → (0.50, 0.30, 0.30) m in 20 s on a table top, tool
  pointing down; posts at y = ∓0.46 m make the elbow switch sides near t = 10 s. ≥ 145 / 360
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
    - {type: line, start_m: [0.50, -0.30, 0.30], end_m: [0.50, 0.30, 0.30], duration_s: 20.0}
world:
  working_object:
    - {type: box, center_m: [0.55, 0.0, 0.05], half_extents_m: [0.25, 0.60, 0.25]}   # table, top at z = 0.30
  obstacles:
    - {type: cylinder, center_m: [0.06, -0.46, 0.45], radius_m: 0.04, half_length_m: 0.45, name: post_right}
    - {type: cylinder, center_m: [0.06, 0.46, 0.45], radius_m: 0.04, half_length_m: 0.45, name: post_left}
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
