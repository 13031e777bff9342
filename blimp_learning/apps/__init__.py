"""Apps: the `blimp` CLI, the demo (four nodes in one process), the experiments."""
