"""The ROS shell: every node, message conversion, the graph watch, entry points, bag replay.

The only folder that imports rclpy or message packages.
"""
