"""The four-bar-fork layout (``layout: four_bar_fork``; seed 000, a five-wheel rover).

Per side a four-bar fork (``rover_control.vehicles.four_bar``): a crank hung from the body by
a passive joint carries the coupler (a passive joint on the crank's link) with the front wheel
at its end, and the middle wheel on a strut of its own; a back leg carries a fifth wheel. No
wheel steers: the rover turns by skid steering.

Turning centre. Turning in place, each wheel slides sideways at w (x_i - x_c) and Coulomb
friction pushes back with mu N_i against that sliding; the lateral forces balance (the rover
neither drifts nor is pushed sideways) only when the loads ahead of the line and behind it are
equal: x_c is the load-weighted median of the wheels' x. With this rover's loads on level
ground (the quasi-static model: about 13.6 N on each front wheel, 14.5 N on each middle wheel
and 25.3 N on the back wheel) the median falls on the middle wheels, whose sliding changes
sign there: they are the line, as an unsteered middle axle is for the rocker-bogie. The test
test_five_wheel.py recomputes the median from the quasi-static loads.

Sides are the generic ones (by wheel y; the centre-line back wheel counts as left), and the
contact-angle estimator runs its filter on them (docs/design.md, "The five-wheel rover").
"""

import math
from typing import Sequence

from rover_control.vehicles.base import VehicleError, VehicleLayout


class Layout(VehicleLayout):
    """Four-bar-fork sides; the turning centre on the middle (crank-hung) wheels' line."""

    name = 'four_bar_fork'

    def __init__(self, model):
        super().__init__(model)
        self._middle = self.middle_wheels()

    def middle_wheels(self) -> tuple:
        """The wheels hung from a crank: a link on a passive joint from the root that also
        carries a passive joint (the coupler). Raises VehicleError unless there are two."""
        m = self.model
        cranks = {j.child for j in m.joints.values()
                  if j.kind == 'passive' and j.parent == m.root
                  and any(k.kind == 'passive' and k.parent == j.child
                          for k in m.joints.values())}
        middle = tuple(k for k, w in enumerate(m.wheels) if m.joints[w.joint].parent in cranks)
        if len(middle) != 2:
            raise VehicleError(f'{m.name}: {len(middle)} wheels hang from a fork crank, not 2')
        return middle

    def turning_centre_x(self, centres: Sequence[Sequence[float]]) -> float:
        """x_c (m): the mean x of the two middle wheels' centres (module docstring)."""
        return math.fsum(centres[k][0] for k in self._middle) / len(self._middle)
