"""ROS support shared by the nodes: QoS, message conversion, parameters, diagnostics, spin."""
