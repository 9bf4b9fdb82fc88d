# Obstacle file for avoidman-inspect --obstacles (schema: avoidman_ros/core/obstacles.py;
# primitives: avoidman_ros/core/geometry.py). A PA10 scene: the work table and the two posts of
# config/scenarios/pa10_straight.yaml, plus a small ball near the elbow of the README's example
# configuration q = (0, 0.5, 0, 1.2, 0, 0.6, 0) rad (elbow at (0.216, 0, 0.712) m): the ball's
# surface is 0.092 m from the elbow centre, 0.032 m from the 0.06 m link capsule, inside the
# 0.10 m potential space, so U < 0 there.
#
#   avoidman-inspect --robot pa10 --q 0,0.5,0,1.2,0,0.6,0 --obstacles config/obstacles_example.yaml
obstacles:
  - {type: box, center_m: [0.55, 0.0, 0.05], half_extents_m: [0.25, 0.60, 0.25]}       # table, top z = 0.30
  - {type: cylinder, center_m: [0.06, -0.46, 0.45], radius_m: 0.04, half_length_m: 0.45}   # post, −y side
  - {type: cylinder, center_m: [0.06, 0.46, 0.45], radius_m: 0.04, half_length_m: 0.45}    # post, +y side
  - {type: sphere, center_m: [0.30, 0.0, 0.80], radius_m: 0.03}                          # ball near the elbow
potential:
  gain: 1.0e-3               # FIRAS η
  influence_distance_m: 0.10 # ρ₀
