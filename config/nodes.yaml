# Node parameters (ros__parameters), as `ros2 run avoidman_ros <node> --ros-args --params-file config/nodes.yaml`
# would load them. avoidman-launch writes an equivalent file per run (with the bag path and the
# subscriber counts each node waits for); this one starts a planar_af three-preview episode by hand.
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
controller:
  ros__parameters:
    scenario: planar_af
    mode: multi_preview
    seed: 0
    use_sim_time: true
simulator:
  ros__parameters:
    scenario: planar_af
    mode: multi_preview
    seed: 0
    stepping: lockstep          # or realtime
    resend_timeout_s: 2.0
    required_nodes: [camera_window, planner, controller]
    summary_path: ""
recorder:
  ros__parameters:
    bag_path: bags/planar_af_by_hand.mcap
    topics: [/clock, /joint_states, /joint_command, /camera/targets, /camera/obstacles, /planner/imaginary_manipulators, /avoidman/metrics, /avoidman/summary]
