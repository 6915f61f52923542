"""The articulated-axle layout (``layout: articulated``; seed 001, Ben Amar et al. 1993).

Two axles, four driven wheels. The rear axle is rigid on the platform (base_link); the front
axle hangs from it by a steering joint (theta, position controlled, about the platform's z)
and below it a passive roll joint (gamma, about the axle's x). Both front wheels name the one
steering joint: the whole axle turns, so at any theta both stay square to the radius from the
turning centre, which lies on the rear axle's line (no side slip there; seed 001 section 2.2).

The planar geometry the steering law and the 3D model need: the axle distance l (m), from the
rear axle's midpoint to the steering axis, and the two half-tracks (m).
"""

from dataclasses import dataclass
import math

from rover_control.vehicles.base import VehicleError, VehicleLayout


@dataclass(frozen=True)
class Axles:
    """The articulated vehicle's structure (names from the vehicle file; lengths in m).

    steering, roll: the two front-axle joints. front, rear: wheel indices (left, right).
    axle_distance: l, rear axle midpoint to the steering axis, in base_link's x.
    front_track, rear_track: distance between the two wheel centres of each axle.
    """

    steering: str
    roll: str
    front: tuple
    rear: tuple
    axle_distance: float
    front_track: float
    rear_track: float


class Layout(VehicleLayout):
    """Generic sides (left, right); the turning centre on the rear axle's line; ``axles()``."""

    name = 'articulated'

    def __init__(self, model):
        super().__init__(model)
        self._axles = self._find_axles()

    def axles(self) -> Axles:
        """The vehicle's ``Axles``."""
        return self._axles

    def _find_axles(self) -> Axles:
        m = self.model
        steer = {w.steering for w in m.wheels if w.steering}
        if len(steer) != 1:
            raise VehicleError(f'{m.name}: an articulated vehicle has one steering joint shared '
                               f'by its front wheels, found {sorted(steer)}')
        steering = steer.pop()
        front = tuple(k for k, w in enumerate(m.wheels) if w.steering == steering)
        rear = tuple(k for k, w in enumerate(m.wheels) if not w.steering)
        if len(front) != 2 or len(rear) != 2:
            raise VehicleError(f'{m.name}: needs two front (steered) and two rear wheels, has '
                               f'{len(front)} and {len(rear)}')
        rolls = [j for j in m.chain(m.wheels[front[0]].link) if j.kind == 'passive']
        if len(rolls) != 1:
            raise VehicleError(f'{m.name}: the front axle needs one passive roll joint between '
                               f'the steering joint and the wheels, has {len(rolls)}')
        centres = m.wheel_centres()
        by_y = lambda idx: tuple(sorted(idx, key=lambda k: -centres[k, 1]))  # noqa: E731
        front, rear = by_y(front), by_y(rear)
        for k in rear:
            if any(j.kind != 'wheel' and j.kind != 'fixed' for j in m.chain(m.wheels[k].link)):
                raise VehicleError(f'{m.name}: rear wheel {m.wheels[k].name} must sit on the '
                                   f'platform (no joint but its axle)')
        origin = m.joint_frames()[steering][0]
        rear_mid = 0.5 * (centres[rear[0]] + centres[rear[1]])
        return Axles(steering=steering, roll=rolls[0].name, front=front, rear=rear,
                     axle_distance=float(origin[0] - rear_mid[0]),
                     front_track=float(math.dist(centres[front[0]], centres[front[1]])),
                     rear_track=float(math.dist(centres[rear[0]], centres[rear[1]])))
