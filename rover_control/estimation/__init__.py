"""Estimators: what the sensors say about the ground and the body (contact angles). Imports
rover_control.model only."""
