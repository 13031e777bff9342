"""LQR tracking of a target state-action from the learned model's Jacobians."""
