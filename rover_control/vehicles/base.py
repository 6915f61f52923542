"""The vehicle-layout interface, and the generic layout every other one refines.

A layout answers, from the vehicle's ``RoverModel`` (``rover_control.model.description``):

* ``sides()``: the wheels grouped into the rover's two sides, front to back, with the
  suspension structure of each side if it has one the contact-angle estimator knows in closed
  form (``rover_control.estimation.contact_angles``);
* ``turning_centre_x(centres)``: the body x (m) of the line the instantaneous centre of
  rotation must lie on for the unsteered wheels to roll without side slip (the inverse
  kinematics, ``rover_control.control.kinematics``, IK-1);
* ``skid_steered``: whether the rover turns by skid steering (no wheel steers and the wheels
  are not all on one axle line, so turning slides them sideways: the forward kinematics then
  takes each wheel's lateral motion about that line, not its own).

Frames and units: ``base_link`` (REP 103: x forward, y left, z up), m.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence


class VehicleError(ValueError):
    """The vehicle does not have the structure its layout needs; the message says what."""


@dataclass(frozen=True)
class Side:
    """The wheels of one side of the rover, front to back (indices into model.wheels).

    For a rocker-bogie side: ``rocker`` and ``bogie`` joint names, ``bogie_wheels`` = (front,
    middle), ``rear`` the wheel on the rocker, ``pivot_link`` the bogie link (its origin is
    the bogie pivot). For other layouts these are None and the contact-angle estimator uses
    its filter only.
    """

    name: str
    wheels: tuple
    rocker: Optional[str] = None
    bogie: Optional[str] = None
    bogie_wheels: Optional[tuple] = None
    rear: Optional[int] = None
    pivot_link: Optional[str] = None

    @property
    def rocker_bogie(self) -> bool:
        return self.bogie_wheels is not None


class VehicleLayout:
    """The generic layout: sides by the sign of each wheel centre's y (a centre-line wheel,
    y = 0, counts as left), no closed-form suspension structure.

    Args:
        model: the vehicle's ``RoverModel``.
    """

    name = 'generic'

    def __init__(self, model):
        self.model = model
        self._unsteered = [k for k, w in enumerate(model.wheels) if not w.steering]

    def sides(self) -> tuple:
        """The two sides (``Side``), sorted by name ('left', 'right'); each has >= 2 wheels."""
        centres = self.model.wheel_centres()
        groups: dict = {}
        for k in range(len(self.model.wheels)):
            groups.setdefault('left' if centres[k, 1] >= 0 else 'right', []).append(k)
        return self.checked_sides([Side(name=name, wheels=self._front_to_back(members))
                                   for name, members in groups.items()])

    def turning_centre_x(self, centres: Sequence[Sequence[float]]) -> float:
        """x_c (m): the mean x of the unsteered wheel centres (of every wheel if all steer).

        centres: each wheel's centre (x, y, z) in base_link, in model.wheels order.
        """
        idx = self._unsteered or range(len(centres))
        return math.fsum(centres[k][0] for k in idx) / len(idx)

    @property
    def skid_steered(self) -> bool:
        """True when no wheel steers and the wheel centres' x spread over more than 1 mm."""
        if any(w.steering for w in self.model.wheels):
            return False
        x = self.model.wheel_centres()[:, 0]
        return float(x.max() - x.min()) > 1e-3

    # -- helpers for layouts ------------------------------------------------------------------
    def _front_to_back(self, members) -> tuple:
        centres = self.model.wheel_centres()
        return tuple(sorted(members, key=lambda k: -centres[k, 0]))

    def checked_sides(self, sides) -> tuple:
        """``sides`` sorted by name, after checking each has at least two wheels."""
        for side in sides:
            if len(side.wheels) < 2:
                raise VehicleError(f'{self.model.name}: side {side.name} needs at least two '
                                   f'wheels, has {len(side.wheels)}')
        return tuple(sorted(sides, key=lambda s: s.name))
