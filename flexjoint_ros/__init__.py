"""Flexible-joint SCARA simulation, cascade control and high-gain observer for ROS 2."""

__version__ = '0.1.0'
