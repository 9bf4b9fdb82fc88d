# Node parameters (ros__parameters), as `ros2 run avoidman_ros <node> --ros-args --params-file config/nodes.yaml`
# would load them. avoidman-launch writes an equivalent file per run (with the bag path and the
# subscriber and publisher counts each node waits for); this one starts a planar_af three-preview episode by hand.
camera_window:
  ros__parameters:
    scenario: planar_af
    mode: multi_preview
    seed: 0
    use_sim_time: true
planner:
  ros__parameters:
    scenario: planar_af
    mode: multi_preview
    seed: 0
    use_sim_time: true
    camera_timeout_s: 3.0       # wall time to wait for the camera before using its last data
    camera_staleness_s: 0.5     # sim time the last camera data may stand in, then halt (empty plans)
    marker_period_s: 0.1        # /planner/markers this often in sim time (0: every step)
    diagnostics_period_s: 1.0   # a /diagnostics status at least this often (at once on any change)
controller:
  ros__parameters:
    scenario: planar_af
    mode: multi_preview
    seed: 0
    use_sim_time: true
    plan_timeout_s: 4.0         # wall time to wait for a plan (or the camera) before answering without it
    plan_staleness_s: 0.3       # sim time the last plan may stand in, then local min-norm fallback
    camera_staleness_s: 0.5     # sim time without camera data, then zero-velocity commands (halt)
simulator:
  ros__parameters:
    scenario: planar_af
    mode: multi_preview
    seed: 0
    stepping: lockstep          # or realtime
    resend_timeout_s: 2.0
    command_timeout_s: 6.0      # no valid command for this long: halt the arm and end the episode
    required_nodes: [camera_window, planner, controller]
    marker_period_s: 0.1        # /avoidman/markers this often in sim time (0: every step)
    clock_period_s: 0.1         # /clock this often in sim time (0: with every state; at most 0.5)
    summary_path: ""
recorder:
  ros__parameters:
    bag_path: bags/planar_af_by_hand.mcap
    topics: [/clock, /joint_states, /joint_command, /camera/targets, /camera/obstacles, /planner/imaginary_manipulators, /avoidman/metrics, /avoidman/summary]
