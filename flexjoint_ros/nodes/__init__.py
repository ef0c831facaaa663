"""The graph's rclpy nodes: one module and one executable per node."""
