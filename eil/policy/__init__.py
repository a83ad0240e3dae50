"""Behaviour cloning: the policy networks, their training, and agents for the control loop."""
