"""ROS 2 nodes, later issues."""
