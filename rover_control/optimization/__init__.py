"""The quasi-static model of the rover on its contacts and what is optimised over it: the
torque distribution (OSQP) and the contact bound. Imports rover_control.model only."""
