"""Simulated blimp heave and cart-pole physics, and the sim node standing in for the driver."""
