"""Plain numpy + pinocchio core: no rclpy here, so nodes, runner, benchmarks and tests share it."""
