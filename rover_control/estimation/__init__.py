"""Estimators: what the sensors say about the ground and the body (contact angles, the body
velocity). Imports rover_control.model only."""
