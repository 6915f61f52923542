"""The least wheel-ground friction at which any contact forces could hold the rover still, for
contacts anywhere on it: the quasi-static bound of ``rover_bench climb``.

No rclpy here. The torque optimiser's model (``rover_control.optimization.quasi_static``, seeds
000 and 001) has one contact per wheel, at a known contact angle. Climbing a step taller than a
wheel radius the rover also touches the ground in ways that model cannot describe: a wheel pressed
against the wall while still on the floor touches at two places, and a bogie can rest and slide on
the step's edge while its middle wheel hangs in the air. This module takes the contacts as the
plant reports them (``rover_sim.plant.RoverPlant.contact_points``) and asks the same question
as the optimiser's ``min_friction_ratio``: what is the least friction coefficient at which some
set of contact forces and motor torques holds the rover in equilibrium?

Model (base_link frame, N, m)
-----------------------------
Contact point ``c`` on link ``l_c``, unit normal ``n_c`` (ground -> rover), carries

    F_c = N_c n_c + S_c u_c + W_c v_c          (u_c, v_c: orthonormal tangents)

with ``N_c >= 0`` and the friction force inside the polygon that circumscribes the Coulomb
cone of coefficient ``mu_c``, ``cos(theta_k) S_c + sin(theta_k) W_c <= mu_c N_c`` for
``theta_k = 2 pi k / facets``. The polygon contains the cone, so every force the cone allows
passes and the friction found is never above the cone's (at 16 facets at most 2% below it).
``mu_c`` is the coefficient sought on wheels and the plant's fixed body friction on any other
link. A link other than a wheel that was sliding over the ground (its material point's
velocity along the ground above ``sliding_speed``) slides: its friction is kinetic, against
the slip, ``S_c = -mu_c N_c`` along the slip direction ``u_c`` and ``W_c = 0``. So the bound of
a configuration is what it takes to go through it as the rover did (a bogie dragged over a
step's edge resists with its full friction; it cannot be leaned on to hold the rover back),
while a wheel can do anything its cone allows (any torque, rolling or slipping).

Equilibrium: the whole-rover wrench balance and the passive-joint rows of
``QuasiStaticModel.point_equilibrium`` (virtual work, seed 001 eq. (10) with zero torque at the
passive joints), gravity only (the climb is slow: zero acceleration). A wheel's motor torque is
the moment of its contact forces about its axle through its centre,

    Gamma_i = -a_i . sum_{c on wheel i} (p_c - centre_i) x F_c      (= r T_i for one contact)

within the motor limit, ``|Gamma_i| <= torque_limit``. Steering joints are rigid (position
servos), as in the optimiser. The least coefficient is found by bisection on the feasibility
of that linear programme (scipy's HiGHS).

Not modelled (so a sample where they matter is set aside by the caller, not bounded):
reactions of joint-limit stops, momentum.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
from scipy.optimize import linprog

from rover_control.contact import contact_law
from rover_control.optimization.quasi_static import QuasiStaticError, QuasiStaticModel


def _tangents(normal: np.ndarray) -> tuple:
    """Two unit vectors orthogonal to ``normal`` and to each other."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(normal, u)


class ContactProgram:
    """The linear programme of one configuration: contacts, equilibrium, friction polygon and
    motor limits; ``feasible(mu)`` for a wheel friction ``mu``; ``least_friction()``.

    Args:
        qs: the rover's quasi-static model.
        q: joint angles by name, rad.
        contacts: each with ``link`` (name), ``wheel`` (wheel index, -1 for other links),
            ``point`` and ``normal`` (3,) in base_link, and optionally ``velocity`` (3,) m/s,
            the rover's point relative to the ground (``rover_sim.plant.ContactPoint``).
        up: world up in the body frame.
        torque_limit: motor torque limit, N m (both directions).
        body_friction: Coulomb coefficient of links other than wheels against the ground.
        facets: sides of the friction polygon (>= 3).
        sliding_speed: m/s; a non-wheel contact sliding faster has kinetic friction.
    """

    def __init__(self, qs: QuasiStaticModel, q: Mapping[str, float], contacts: Sequence,
                 up: Sequence[float], torque_limit: float, body_friction: float,
                 facets: int = 16, sliding_speed: float = 2e-3):
        if facets < 3:
            raise ValueError(f'facets must be >= 3, got {facets}')
        if not contacts:
            raise QuasiStaticError('no contacts: nothing can hold the rover')
        links, points, dirs, sliding = [], [], [], []
        for k, c in enumerate(contacts):
            n = np.asarray(c.normal, dtype=float)
            n = n / np.linalg.norm(n)
            u, v = _tangents(n)
            vel = getattr(c, 'velocity', None)
            if c.wheel < 0 and vel is not None:
                slip = np.asarray(vel, dtype=float)
                slip = slip - (slip @ n) * n
                if np.linalg.norm(slip) > sliding_speed:
                    u = slip / np.linalg.norm(slip)
                    v = np.cross(n, u)
                    sliding.append(k)
            links += [c.link] * 3
            points += [c.point] * 3
            dirs += [n, u, v]
        self.sliding = tuple(sliding)
        a_eq, b_eq = qs.point_equilibrium(q, links, points, dirs, up)
        m = len(contacts)
        # kinetic friction of the sliding contacts: S_c + mu_b N_c = 0, W_c = 0
        kinetic = np.zeros((2 * len(sliding), 3 * m))
        for r, k in enumerate(sliding):
            kinetic[2 * r, 3 * k] = body_friction
            kinetic[2 * r, 3 * k + 1] = 1.0
            kinetic[2 * r + 1, 3 * k + 2] = 1.0
        self.a_eq = np.vstack([a_eq, kinetic])
        self.b_eq = np.concatenate([b_eq, np.zeros(kinetic.shape[0])])
        cone = contact_law('coulomb').bounding_rows(facets)        # (facets, 2)
        # rows: facet k of contact c; columns x = [N_c, S_c, W_c] per contact
        tangential = np.zeros((m * facets, 3 * m))
        normal_part = np.zeros((m * facets, 3 * m))
        on_wheel = np.array([c.wheel >= 0 for c in contacts])
        for k in range(m):
            rows = slice(k * facets, (k + 1) * facets)
            tangential[rows, 3 * k + 1] = cone[:, 0]
            tangential[rows, 3 * k + 2] = cone[:, 1]
            normal_part[rows, 3 * k] = -1.0
        wheel_rows = np.repeat(on_wheel, facets)
        self._wheel_normal = normal_part * wheel_rows[:, None]
        self._body_part = tangential + body_friction * normal_part * (~wheel_rows)[:, None]
        # motor torque rows: Gamma_i = -a_i . sum (p_c - centre_i) x F_c
        axle, centre = qs.wheel_axles_and_centres(q)
        torque = np.zeros((axle.shape[0], 3 * m))
        for k, c in enumerate(contacts):
            if c.wheel < 0:
                continue
            arm = np.asarray(c.point, dtype=float) - centre[c.wheel]
            for j in range(3):
                torque[c.wheel, 3 * k + j] = -axle[c.wheel] @ np.cross(arm, dirs[3 * k + j])
        used = np.abs(torque).sum(axis=1) > 0
        torque = torque[used]
        self._torque_rows = np.vstack([torque, -torque])
        self._torque_rhs = np.full(2 * torque.shape[0], float(torque_limit))
        self._bounds = [(0.0, None), (None, None), (None, None)] * m

    def feasible(self, mu: float) -> bool:
        """Whether some contact forces and motor torques hold the rover at wheel friction mu."""
        a_fric = self._body_part + mu * self._wheel_normal
        a_ub = np.vstack([a_fric, self._torque_rows])
        b_ub = np.concatenate([np.zeros(a_fric.shape[0]), self._torque_rhs])
        res = linprog(np.zeros(a_ub.shape[1]), A_ub=a_ub, b_ub=b_ub, A_eq=self.a_eq,
                      b_eq=self.b_eq, bounds=self._bounds, method='highs')
        return res.status == 0

    def least_friction(self, high: float = 5.0, tolerance: float = 1e-3) -> float:
        """The least wheel friction (within ``tolerance``) at which ``feasible`` holds;
        ``math.inf`` when not even ``high`` does."""
        if not self.feasible(high):
            return math.inf
        if self.feasible(0.0):
            return 0.0
        lo, hi = 0.0, high
        while hi - lo > tolerance:
            mid = 0.5 * (lo + hi)
            if self.feasible(mid):
                hi = mid
            else:
                lo = mid
        return hi


def least_wheel_friction(qs: QuasiStaticModel, q: Mapping[str, float], contacts: Sequence,
                         up: Sequence[float], torque_limit: float, body_friction: float,
                         facets: int = 16, high: float = 5.0, tolerance: float = 1e-3,
                         sliding_speed: float = 2e-3) -> float:
    """The least wheel-ground friction coefficient at which contact forces within their
    friction cones (kinetic on sliding links) and motor torques within ``torque_limit``
    (N m) hold the rover in quasi-static equilibrium in configuration ``q`` (rad) with these
    contacts (module docstring); ``math.inf`` above ``high``."""
    return ContactProgram(qs, q, contacts, up, torque_limit, body_friction, facets,
                          sliding_speed).least_friction(high, tolerance)
