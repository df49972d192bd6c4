"""Runnable examples of the m4m ROS interfaces for task executives."""
