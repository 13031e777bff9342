"""Online multi-task GP learning of a blimp's vertical dynamics (numpy core, thin ROS shell)."""

__version__ = '0.1.0'
