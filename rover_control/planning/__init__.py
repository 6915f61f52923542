"""Planning: seed 001's terrain-aware path planner (Ben Amar et al. 1993, section 6).

``paths.py``: the nominal path through the sub-goals, its deformations by heading offsets and
the steering check of each candidate. ``placement.py``: a vehicle's static pose on a terrain
(every wheel touching). ``planner.py``: each candidate simulated statically along the path
(placement, quasi-static contact forces, friction ellipse), rejected with its reason or ranked
by distance, energy or risk. ``follower.py``: pure pursuit along a plan. Pure numpy/scipy:
never imports rclpy. Imports rover_control.model, .vehicles, .contact, .control (the steering
law) and .optimization (the quasi-static model).
"""
