"""Node parameters without rclpy: one dataclass per node, coerced and validated by one function.

Params files are read as rcl reads them (``params_file``).
"""
