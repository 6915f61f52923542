"""The four-bar front fork of seed 000 (a five-wheel rover, sections 3-4): loop closure,
singularities, the coupler curve of the wheel axle X, and the design of the link lengths.

Frame and conventions (SI: m, rad). The fork frame is the rover's side plane: x forward, z up,
A (the crank's pivot on the chassis) at the origin, D (the rocker's pivot) straight above A at
(0, a4). An angle is measured as the seed does, from +z towards +x: a link of length l at angle
t points along l u(t) with u(t) = (sin t, cos t). That is a positive rotation about the side
plane's normal +y (REP 103: y left), so the angles are the URDF joint positions of joints with
axis (0, 1, 0) whose links lie along their local +z at zero. Links:

* crank AB, length a1, absolute angle p at A (the input);
* coupler BX, through C, BC = a2, BX = ratio * a2 (ratio 2: C is the midpoint of BX, seed eqs.
  (1)-(2), Chebyshev's lambda proportion); its angle at B relative to the crank is q, so its
  absolute angle is p + q;
* rocker DC, length a3, absolute angle s at D.

Loop closure at C (B + BC = D + DC), written in the seed's order, z then x:

    (L1)  f1 = a1 cos p + a2 cos(p+q) - a4 - a3 cos s = 0                       seed (7)
    (L2)  f2 = a1 sin p + a2 sin(p+q) - a3 sin s = 0                            seed (8)

(L2) is seed (8) as printed. Seed (7) prints -a1 cos p: a sign slip, since its own eq. (1) has
+a1 cos p, and its input column K (first row a1 sin p - a2 sin(p+q)) is the derivative of
that slip; (L1) is the consistent form. Seed (5)-(6) equate C on the left with X seen from D
on the right (the a2 terms cancel), and seed (3)-(4) leave out D's offset a4; (L1)-(L2) are
what remains after both are put right. The passive Jacobian d(f1, f2)/d(q, s) is

    J = [[-a2 sin(p+q),  a3 sin s],
         [ a2 cos(p+q), -a3 cos s]]                                             seed (9) *K

exactly the seed's *K, with det J = a2 a3 sin(p+q-s) (seed (11)-(12)). It vanishes when the
coupler and the rocker are parallel (seed (13)-(15)): B, C, D collinear, where the two
assembly branches meet and the input p reaches the end of its range. The input column
(seed (9) K, with the sign of a1 sin p put right) is df/dp = (-a1 sin p - a2 sin(p+q),
a1 cos p + a2 cos(p+q)), so (dq/dp, ds/dp) = -J^-1 df/dp.

The branch of an assembly is sign(sin(p+q-s)) = sign(det J): the orientation of the triangle
B C D, which is constant along a branch and flips only through the singularity. The
singularity margin is |sin(p+q-s)| = sin(gamma), gamma in [0, pi] the angle at C between the
coupler and the rocker (the transmission angle): 0 at the singularity, 1 when they are
perpendicular.

``FourBar`` holds the mechanism (residual, Jacobian, Newton ``solve``, circle-intersection
``closed_form``, ``points``, ``trace``, ``coupler_curve``); ``stroke_figures`` measures the
stroke and the straightness of X over an input range; ``design_fork`` chooses the link
lengths (SLSQP), ``max_stroke`` finds the most stroke any fork gives over an input range.
``FORK`` is the chosen design, with ``FORK_BRANCH`` and its stroke range ``FORK_RANGE``
(-145..-55 deg: 0.20 m, 2.8 mm from vertical); ``fork_pose``, ``nominal_input`` and ``stops``
give its pose for a vehicle file. The seed's 0.20 m over -110..-90 deg is not reachable with
the margin kept (at most 0.137 m). The derivation, the design problem and the figures beside
the seed's claim are in docs/design.md, "The five-wheel rover".

Pure: numpy / scipy; ``main`` draws docs/four_bar_fork.png with matplotlib.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
from pathlib import Path
import sys
from typing import Optional, Sequence

import numpy as np
from scipy.optimize import brentq, minimize
from scipy.stats import qmc


class FourBarError(ValueError):
    """The loop cannot close, Newton did not converge, or a step would cross a singularity;
    the message says which, and at which input angle."""


def _unit(angle) -> np.ndarray:
    """u(t) = (sin t, cos t): the direction at angle t from +z towards +x."""
    angle = np.asarray(angle, dtype=float)
    return np.stack([np.sin(angle), np.cos(angle)], axis=-1)


def _angle(v) -> np.ndarray:
    """The angle of vector(s) v = (x, z) from +z towards +x, in (-pi, pi]."""
    v = np.asarray(v, dtype=float)
    return np.arctan2(v[..., 0], v[..., 1])


def _wrap(angle):
    """An angle (or array) in (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


@dataclass(frozen=True)
class FourBar:
    """The fork ABCD with coupler point X (lengths in m; ``ratio`` = BX / BC, 2 in the seed).

    Methods taking (p, q, s) accept floats; ``closed_form`` and ``coupler_curve`` also take an
    array of p. Angles in rad, in the module's convention (from +z towards +x).
    """

    a1: float
    a2: float
    a3: float
    a4: float
    ratio: float = 2.0

    def __post_init__(self):
        lengths = (self.a1, self.a2, self.a3, self.a4, self.ratio)
        if not all(math.isfinite(v) and v > 0.0 for v in lengths):
            raise FourBarError(f'four-bar lengths and ratio must be finite and > 0, got '
                               f'{lengths}')

    # -- the loop -----------------------------------------------------------------------------
    def residual(self, p: float, q: float, s: float) -> np.ndarray:
        """(f1, f2) of (L1)-(L2), m: C reached through the crank minus C through the rocker."""
        return np.array([
            self.a1 * math.cos(p) + self.a2 * math.cos(p + q) - self.a4 - self.a3 * math.cos(s),
            self.a1 * math.sin(p) + self.a2 * math.sin(p + q) - self.a3 * math.sin(s)])

    def jacobian(self, p: float, q: float, s: float) -> np.ndarray:
        """d(f1, f2)/d(q, s) (m/rad), the seed's *K (eq. (9))."""
        return np.array([[-self.a2 * math.sin(p + q), self.a3 * math.sin(s)],
                         [self.a2 * math.cos(p + q), -self.a3 * math.cos(s)]])

    def input_column(self, p: float, q: float, s: float) -> np.ndarray:
        """d(f1, f2)/dp (m/rad), the seed's K (eq. (9)) with the sign of a1 sin p put right."""
        return np.array([-self.a1 * math.sin(p) - self.a2 * math.sin(p + q),
                         self.a1 * math.cos(p) + self.a2 * math.cos(p + q)])

    def determinant(self, p: float, q: float, s: float) -> float:
        """det J = a2 a3 sin(p+q-s) (m^2), seed eq. (12)."""
        return self.a2 * self.a3 * math.sin(p + q - s)

    def rates(self, p: float, q: float, s: float) -> np.ndarray:
        """(dq/dp, ds/dp) = -J^-1 df/dp at an assembled pose (dimensionless)."""
        return -np.linalg.solve(self.jacobian(p, q, s), self.input_column(p, q, s))

    def singularity_margin(self, p: float, q: float, s: float) -> float:
        """|sin(p+q-s)| = sin(gamma), gamma the angle at C between coupler and rocker: 0 when
        B, C, D are collinear (det J = 0), 1 when coupler and rocker are perpendicular."""
        return abs(math.sin(p + q - s))

    # -- assembling ---------------------------------------------------------------------------
    def solve(self, p: float, guess: Sequence[float], tol: float = 1e-12,
              max_iter: int = 50) -> tuple:
        """(q, s) closing the loop at input p, by Newton's method from guess (q, s) with the
        analytic Jacobian. Converged when |f| <= tol * (a1 + a2 + a3 + a4) and the last step
        is below sqrt(tol) rad (quadratic convergence makes the next one ~tol). Raises
        FourBarError when J is singular (margin below 1e-12) or after ``max_iter`` steps."""
        q, s = (float(v) for v in guess)
        scale = self.a1 + self.a2 + self.a3 + self.a4
        for _ in range(max_iter):
            f = self.residual(p, q, s)
            if self.singularity_margin(p, q, s) < 1e-12:
                raise FourBarError(f'four-bar: singular Jacobian at p = {math.degrees(p):.4f} '
                                   f'deg (B, C, D collinear)')
            step = np.linalg.solve(self.jacobian(p, q, s), -f)
            q, s = q + step[0], s + step[1]
            if np.max(np.abs(step)) < math.sqrt(tol) and \
                    np.max(np.abs(self.residual(p, q, s))) <= tol * scale:
                return float(_wrap(q)), float(_wrap(s))
        raise FourBarError(f'four-bar: Newton did not converge in {max_iter} steps at p = '
                           f'{math.degrees(p):.4f} deg (|f| = {np.max(np.abs(f)):.3g} m): the '
                           f'loop may not close there')

    def _assemble(self, p, branch: int) -> tuple:
        """B, C, X, q, s, cos(gamma), |BD|^2 at inputs p on ``branch``, without checks: where
        the loop cannot close the circle intersection is clipped to the nearest tangency."""
        a1, a2, a3 = self.a1, self.a2, self.a3
        p = np.asarray(p, dtype=float)
        b = a1 * _unit(p)
        bd = np.array([0.0, self.a4]) - b
        r2 = np.sum(bd * bd, axis=-1)
        r = np.sqrt(r2)
        beta = np.arccos(np.clip((a2 * a2 + r2 - a3 * a3) / (2.0 * a2 * r), -1.0, 1.0))
        phi = _angle(bd) - branch * beta       # coupler angle p + q; sign(sin(p+q-s)) = branch
        c = b + a2 * _unit(phi)
        x = b + self.ratio * a2 * _unit(phi)
        s = _angle(c - np.array([0.0, self.a4]))
        cos_gamma = (a2 * a2 + a3 * a3 - r2) / (2.0 * a2 * a3)
        return b, c, x, _wrap(phi - p), s, cos_gamma, r2

    def closes(self, p) -> np.ndarray:
        """Whether the loop can close at input(s) p: |a2 - a3| <= |BD| <= a2 + a3 (to 1e-12
        of a2 + a3, so that a singular input computed in floating point still closes)."""
        r = np.sqrt(self._assemble(p, 1)[6])
        tol = 1e-12 * (self.a2 + self.a3)
        return (abs(self.a2 - self.a3) - tol <= r) & (r <= self.a2 + self.a3 + tol)

    def closed_form(self, p, branch: int) -> tuple:
        """(q, s) at input(s) p on ``branch`` (+1: sin(p+q-s) > 0, -1: < 0), from the
        intersection of the circles about B (radius a2) and D (radius a3). Raises FourBarError
        where the loop cannot close (|BD| outside [|a2 - a3|, a2 + a3])."""
        if branch not in (1, -1):
            raise FourBarError(f'four-bar: branch must be +1 or -1, got {branch!r}')
        ok = self.closes(p)
        if not np.all(ok):
            bad = np.degrees(np.atleast_1d(np.asarray(p, dtype=float))[~np.atleast_1d(ok)])
            raise FourBarError(f'four-bar: the loop cannot close at p = {bad[0]:.4f} deg '
                               f'(|BD| outside [|a2 - a3|, a2 + a3])')
        _, _, _, q, s, _, _ = self._assemble(p, branch)
        if np.ndim(q) == 0:
            return float(q), float(s)
        return q, s

    def singular_inputs(self) -> np.ndarray:
        """The inputs p in (-pi, pi] where B, C, D are collinear (|BD| = a2 + a3 or |a2 - a3|),
        sorted; empty for a crank that turns fully. |BD|^2 = a1^2 + a4^2 - 2 a1 a4 cos p."""
        found = []
        for r in (self.a2 + self.a3, abs(self.a2 - self.a3)):
            c = (self.a1 ** 2 + self.a4 ** 2 - r * r) / (2.0 * self.a1 * self.a4)
            if abs(c) <= 1.0:
                found += [math.acos(c), -math.acos(c)]
        return np.array(sorted(set(found)))

    def feasible_range(self, around: float) -> tuple:
        """(p_lo, p_hi): the interval of inputs containing ``around`` over which the loop
        closes, bounded by singular inputs (p_lo may be below -pi, p_hi above pi); (-inf, inf)
        for a crank that turns fully. Raises FourBarError if it does not close at ``around``."""
        if not self.closes(around):
            raise FourBarError(f'four-bar: the loop cannot close at p = '
                               f'{math.degrees(around):.4f} deg')
        sing = self.singular_inputs()
        if sing.size == 0:
            return -math.inf, math.inf
        rel = np.mod(sing - around, 2.0 * math.pi)
        return around - (2.0 * math.pi - rel.max()), around + rel.min()

    def points(self, p: float, q: float, s: float) -> tuple:
        """A, B, C, D, X (each an (x, z) array, m, fork frame). C is the crank side's C
        (B + a2 u(p+q)); it equals D + a3 u(s) when the loop closes."""
        a = np.zeros(2)
        b = self.a1 * _unit(p)
        c = b + self.a2 * _unit(p + q)
        d = np.array([0.0, self.a4])
        x = b + self.ratio * self.a2 * _unit(p + q)
        return a, b, c, d, x

    def trace(self, p_values: Sequence[float], guess: Sequence[float],
              min_margin: float = 1e-3) -> tuple:
        """(q, s) arrays along monotonic inputs ``p_values``: Newton at each p from the last
        solution advanced by its tangent (``rates``), starting from ``guess`` at p_values[0].
        Raises FourBarError naming the p at which a step would cross a singularity: the
        determinant changes sign (the solution jumped branch), the margin drops below
        ``min_margin``, or Newton fails (the loop no longer closes)."""
        p_values = np.asarray(p_values, dtype=float)
        steps = np.diff(p_values)
        monotonic = bool(np.all(steps > 0) or np.all(steps < 0))
        if p_values.ndim != 1 or p_values.size == 0 or not monotonic:
            raise FourBarError('four-bar: trace needs a strictly monotonic 1-D array of p')
        qs, ss = np.empty(p_values.size), np.empty(p_values.size)
        q, s = guess
        sign = 0.0
        for k, p in enumerate(p_values):
            if k:
                dq, ds = self.rates(p_values[k - 1], q, s)
                q, s = q + dq * steps[k - 1], s + ds * steps[k - 1]
            try:
                q, s = self.solve(p, (q, s))
            except FourBarError as exc:
                raise FourBarError(f'four-bar: trace stops at p = {math.degrees(p):.4f} deg: '
                                   f'{exc}') from None
            det = self.determinant(p, q, s)
            if sign and math.copysign(1.0, det) != sign:
                raise FourBarError(f'four-bar: trace refuses to step through a singularity '
                                   f'between p = {math.degrees(p_values[k - 1]):.4f} and '
                                   f'{math.degrees(p):.4f} deg (det J changed sign)')
            if self.singularity_margin(p, q, s) < min_margin:
                raise FourBarError(f'four-bar: trace stops at p = {math.degrees(p):.4f} deg: '
                                   f'singularity margin {self.singularity_margin(p, q, s):.3g}'
                                   f' < {min_margin:.3g} (B, C, D nearly collinear)')
            sign = math.copysign(1.0, det)
            qs[k], ss[k] = q, s
        return qs, ss

    def coupler_curve(self, p_values, branch: int) -> np.ndarray:
        """X (n x 2, m, fork frame) at each input of ``p_values`` on ``branch``; raises
        FourBarError where the loop cannot close."""
        self.closed_form(p_values, branch)
        return np.atleast_2d(self._assemble(p_values, branch)[2])

    def envelope(self, p_values, branch: int) -> np.ndarray:
        """(x_min, x_max, z_min, z_max) of A, B, C, D, X over the inputs (m, fork frame)."""
        self.closed_form(p_values, branch)
        b, c, x = (np.atleast_2d(v) for v in self._assemble(p_values, branch)[:3])
        pts = np.vstack([b, c, x, [[0.0, 0.0], [0.0, self.a4]]])
        return np.array([pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max()])


# -- stroke and straightness ------------------------------------------------------------------
@dataclass(frozen=True)
class StrokeFigures:
    """How far and how straight X travels over an input range (fork frame, m and rad).

    stroke: vertical travel, max z - min z of X.
    straightness: the largest horizontal distance of X from the best vertical line, the line
        x = x_line = (max x + min x) / 2 that minimises it (half the horizontal spread).
    straightness_ratio: straightness / stroke.
    line_deviation: the largest perpendicular distance of X from its least-squares straight
        line (any direction), and line_tilt that line's angle from vertical: how straight the
        path is whatever its direction.
    path_tilt: the largest angle of the path's tangent from vertical (the seed's case for a
        vertical path: the angle between the direction the wheel may move and a vertical
        step's push on it).
    min_margin: the least |sin(p+q-s)| over the range.
    monotonic: X's z moves one way only as p moves one way (no reversal inside the stroke).
    """

    stroke: float
    straightness: float
    straightness_ratio: float
    x_line: float
    line_deviation: float
    line_tilt: float
    path_tilt: float
    min_margin: float
    monotonic: bool


def _sample(p_range, n: int) -> np.ndarray:
    lo, hi = (float(v) for v in p_range)
    if not hi > lo:
        raise FourBarError(f'four-bar: an input range needs p_hi > p_lo, got '
                           f'({math.degrees(lo):.3f}, {math.degrees(hi):.3f}) deg')
    return np.linspace(lo, hi, n)


def stroke_figures(bar: FourBar, p_range: Sequence[float], branch: int,
                   samples: int = 401) -> StrokeFigures:
    """The ``StrokeFigures`` of X over inputs p in ``p_range`` = (p_lo, p_hi) on ``branch``,
    from ``samples`` evenly spaced inputs; the tangent from the exact rate
    d(p+q)/dp = -a1 sin(p-s) / (a2 sin(p+q-s)). Raises FourBarError where the loop cannot
    close inside the range."""
    p = _sample(p_range, samples)
    q, s = bar.closed_form(p, branch)
    x = bar.coupler_curve(p, branch)
    phi = p + q
    # dX/dp = a1 u'(p) + ratio a2 u'(p+q) dphi/dp, dphi/dp = -a1 sin(p-s) / (a2 sin(phi-s))
    dphi = -bar.a1 * np.sin(p - s) / (bar.a2 * np.sin(phi - s))
    vel = bar.a1 * _unit(p + 0.5 * np.pi) + bar.ratio * bar.a2 * _unit(phi + 0.5 * np.pi) \
        * dphi[:, None]
    stroke = float(np.ptp(x[:, 1]))
    x_line = 0.5 * float(x[:, 0].max() + x[:, 0].min())
    straightness = 0.5 * float(np.ptp(x[:, 0]))
    centred = x - x.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    along = vt[0]
    normal = np.array([-along[1], along[0]])
    dz = np.diff(x[:, 1])
    return StrokeFigures(
        stroke=stroke, straightness=straightness,
        straightness_ratio=straightness / stroke if stroke > 0 else math.inf, x_line=x_line,
        line_deviation=float(np.max(np.abs(centred @ normal))),
        line_tilt=float(math.atan(abs(along[0] / along[1])) if along[1] else 0.5 * math.pi),
        path_tilt=float(np.max(np.arctan2(np.abs(vel[:, 0]), np.abs(vel[:, 1])))),
        min_margin=float(np.min(np.abs(np.sin(phi - s)))),
        monotonic=bool(np.all(dz > 0) or np.all(dz < 0)))


# -- design -----------------------------------------------------------------------------------
SEED_RANGE = (math.radians(-110.0), math.radians(-90.0))   # seed 000 fig. 5, rad
WHEEL_DIAMETER = 0.10     # m, seed 000 section 3
STROKE = 0.20             # m, twice the wheel diameter (seed 000 section 3)
MARGIN = math.sin(math.radians(20.0))   # least |sin(p+q-s)| over the stroke
LINKS = (0.03, 0.30)      # m, every link length a1..a4 within these
BOX = (0.45, 0.40)        # m, (length x, height z) of the box holding A, B, C, D, X
LEAD = 0.05               # m, X ahead of every joint by at least this (one wheel radius)


@dataclass(frozen=True)
class ForkDesign:
    """A fork design: the mechanism, its assembly branch, the input range of its stroke
    (rad), the figures there and its envelope (x_min, x_max, z_min, z_max of A..X, m)."""

    bar: FourBar
    branch: int
    p_range: tuple
    figures: StrokeFigures
    envelope: np.ndarray


class _Problem:
    """The smooth NLP behind ``design_fork`` and ``max_stroke``, at ``samples`` inputs.

    Variables z = (a1, a2, a3, a4, x_c, t, x_lo, z_lo): the links, the vertical line x = x_c,
    the straightness bound t (every |X_x - x_c| <= t, the epigraph form of the minimax) and
    the box's lower corner. Every constraint is a smooth function of z, >= 0.
    """

    def __init__(self, p_range, branch, rise, stroke, margin, links, box, lead, ratio,
                 samples):
        self.p = _sample(p_range, samples)
        self.branch, self.rise, self.stroke = branch, rise, stroke
        self.cos_limit = math.sqrt(1.0 - margin * margin)
        self.links, self.box, self.lead, self.ratio = links, box, lead, ratio

    def bar(self, z) -> FourBar:
        return FourBar(*(float(v) for v in z[:4]), ratio=self.ratio)

    def geometry(self, z) -> tuple:
        return self.bar(z)._assemble(self.p, self.branch)

    def constraints(self, z) -> np.ndarray:
        b, c, x, _, _, cos_gamma, _ = self.geometry(z)
        xc, t, x_lo, z_lo = z[4:8]
        zx = self.rise * x[:, 1]
        parts = [t - (x[:, 0] - xc), t + (x[:, 0] - xc),
                 self.cos_limit - cos_gamma, self.cos_limit + cos_gamma, np.diff(zx),
                 [zx[-1] - zx[0] - self.stroke]]
        if self.box is not None:
            pts = np.vstack([b, c, x, [[0.0, 0.0], [0.0, z[3]]]])
            parts += [pts[:, 0] - x_lo, x_lo + self.box[0] - pts[:, 0],
                      pts[:, 1] - z_lo, z_lo + self.box[1] - pts[:, 1]]
        if self.lead is not None:
            parts += [x[:, 0] - b[:, 0] - self.lead, x[:, 0] - c[:, 0] - self.lead,
                      x[:, 0] - self.lead]
        return np.concatenate([np.atleast_1d(v) for v in parts])

    def start(self, links) -> np.ndarray:
        z = np.concatenate([links, np.zeros(4)])
        b, c, x = self.geometry(z)[:3]
        pts = np.vstack([b, c, x, [[0.0, 0.0], [0.0, links[3]]]])
        z[4] = 0.5 * (x[:, 0].max() + x[:, 0].min())
        z[5] = 0.5 * np.ptp(x[:, 0])
        z[6], z[7] = pts[:, 0].min(), pts[:, 1].min()
        return z

    def bounds(self) -> list:
        return [self.links] * 4 + [(-2.0, 2.0), (0.0, 1.0), (-2.0, 2.0), (-2.0, 2.0)]

    def feasible(self, z, tol: float = 1e-7) -> bool:
        return bool(np.min(self.constraints(z)) >= -tol)


def _starts(starts, links) -> np.ndarray:
    """Link-length starts (n x 4, m): FORK's, then ``starts`` given as an array of lengths,
    or as a count of deterministic points of a scrambled Halton sequence (seed 0) over the
    link bounds; clipped to the bounds."""
    fork = np.array([[FORK.a1, FORK.a2, FORK.a3, FORK.a4]])
    if np.ndim(starts) == 0:
        count = int(starts)
        extra = np.empty((0, 4))
        if count > 0:
            unit = qmc.Halton(d=4, scramble=True, seed=0).random(count)
            extra = qmc.scale(unit, [links[0]] * 4, [links[1]] * 4)
    else:
        extra = np.asarray(starts, dtype=float).reshape(-1, 4)
    return np.clip(np.vstack([fork, extra]), links[0], links[1])


def design_fork(p_range: Sequence[float] = None, stroke: float = STROKE,
                margin: float = MARGIN, links: Sequence[float] = LINKS,
                box: Optional[Sequence[float]] = BOX, lead: Optional[float] = LEAD,
                ratio: float = 2.0, starts=0, samples: int = 41) -> ForkDesign:
    """The link lengths with the straightest X over ``p_range`` (default ``FORK_RANGE``):
    least ``StrokeFigures.straightness`` for a stroke of at least ``stroke`` (m), X's height
    monotonic in p, subject to: the singularity margin |sin(p+q-s)| >= ``margin`` at every
    input of the range, every link in ``links`` (m), A, B, C, D, X inside a ``box`` =
    (length, height) (m) over the range, and X ahead of every joint by ``lead`` (m) (None
    drops the box or the lead). The constraints hold at ``samples`` evenly spaced inputs; the
    returned figures are measured at 401.

    Method: SLSQP (scipy.optimize.minimize) on the epigraph form of the minimax (``_Problem``):
    with the bound t as a variable the objective and every constraint are smooth, there are 8
    variables, and SLSQP takes the ~800 inequality constraints and the bounds directly (a
    penalty method or Nelder-Mead on the non-smooth max would not). It is local and
    deterministic: with ``starts`` = 0 it refines FORK on FORK's branch and direction of rise
    (a few tens of ms: what the tests run); with ``starts`` a count of Halton points (or an
    array of link lengths) it runs from FORK and from each of them on both branches and both
    directions of rise (about a minute for 16). Raises FourBarError if no run meets the
    constraints (``max_stroke`` tells how much stroke the range allows at all).
    """
    p_range = FORK_RANGE if p_range is None else tuple(float(v) for v in p_range)
    seeds = _starts(starts, links)
    combos = [(FORK_BRANCH, FORK_RISE)]
    if len(seeds) > 1:
        combos += [(b, r) for b in (1, -1) for r in (1, -1) if (b, r) != combos[0]]
    best = None
    for branch, rise in combos:
        prob = _Problem(p_range, branch, rise, stroke, margin, links, box, lead, ratio, samples)
        for links0 in seeds:
            res = minimize(lambda z: z[5], prob.start(links0), method='SLSQP',
                           bounds=prob.bounds(),
                           constraints=[{'type': 'ineq', 'fun': prob.constraints}],
                           options={'maxiter': 200, 'ftol': 1e-12})
            if prob.feasible(res.x) and (best is None or res.x[5] < best[0].x[5] - 1e-9):
                best = (res, prob)
    if best is None:
        raise FourBarError(f'four-bar: no fork meets stroke {stroke:.3f} m with margin '
                           f'{margin:.3f} over p in [{math.degrees(p_range[0]):.2f}, '
                           f'{math.degrees(p_range[1]):.2f}] deg within the link and box '
                           f'limits (max_stroke gives the most any fork reaches there)')
    res, prob = best
    bar = prob.bar(res.x)
    return ForkDesign(bar=bar, branch=prob.branch, p_range=p_range,
                      figures=stroke_figures(bar, p_range, prob.branch),
                      envelope=bar.envelope(np.linspace(*p_range, 401), prob.branch))


def max_stroke(p_range: Sequence[float] = SEED_RANGE, margin: float = MARGIN,
               links: Sequence[float] = LINKS, box: Optional[Sequence[float]] = None,
               lead: Optional[float] = None, ratio: float = 2.0, starts=24,
               combos: Sequence[tuple] = ((1, 1), (1, -1), (-1, 1), (-1, -1)),
               samples: int = 41) -> tuple:
    """(stroke in m, ForkDesign): the most vertical travel of X any fork gives over
    ``p_range`` with the margin and links (and, when given, the box and lead) of
    ``design_fork``, straightness free; X's height still monotonic in p. SLSQP from FORK and
    ``starts`` (a count of Halton points or an array of lengths) for each (branch, rise) of
    ``combos`` (rise +1: X rises as p increases): the best found, not a proof of the global
    maximum."""
    p_range = tuple(float(v) for v in p_range)
    seeds = _starts(starts, links)
    best = None
    for branch, rise in combos:
        prob = _Problem(p_range, branch, rise, 0.0, margin, links, box, lead, ratio, samples)

        def travel(z, prob=prob):
            zx = prob.rise * prob.geometry(z)[2][:, 1]
            return zx[-1] - zx[0]

        for links0 in seeds:
            res = minimize(lambda z, f=travel: -f(z), prob.start(links0), method='SLSQP',
                           bounds=prob.bounds(),
                           constraints=[{'type': 'ineq', 'fun': prob.constraints}],
                           options={'maxiter': 200, 'ftol': 1e-12})
            if prob.feasible(res.x) and (best is None or travel(res.x) > best[0]):
                best = (travel(res.x), prob.bar(res.x), branch)
    if best is None:
        raise FourBarError('four-bar: no fork meets the margin and limits over the range')
    value, bar, branch = best
    return value, ForkDesign(bar=bar, branch=branch, p_range=p_range,
                             figures=stroke_figures(bar, p_range, branch),
                             envelope=bar.envelope(np.linspace(*p_range, 401), branch))


# The chosen design (docs/design.md, "The five-wheel rover"): lengths rounded to 0.1 mm.
FORK = FourBar(a1=0.1345, a2=0.2247, a3=0.3000, a4=0.2804)
FORK_BRANCH = -1
FORK_RISE = -1
FORK_RANGE = (math.radians(-145.0), math.radians(-55.0))
# The crank's stop 40 deg past the stroke's bottom (p = -15 deg, margin >= 0.50): the middle
# wheel, on the crank, can then rise 0.127 m above the front wheel (chassis frame) when it
# follows it up an obstacle; with the stop at the stroke's bottom it could rise 0.047 m, and the
# rover stuck on a 1 D step (docs/design.md, "The five-wheel rover").
FORK_DROOP = math.radians(40.0)


# -- the fork in a vehicle file ---------------------------------------------------------------
@dataclass(frozen=True)
class ForkPose:
    """The fork at one input (fork frame: A at the origin, x forward, z up; m, rad).

    p, q, s: the joint positions of joint A (chassis -> crank), joint B (crank -> coupler) and
    joint D (chassis -> rocker), each about +y, for links lying along their local +z at zero
    (crank: B at (0, 0, a1); coupler: C at (0, 0, a2), X at (0, 0, ratio a2); rocker: C at
    (0, 0, a3)). angle_c = p + q - s, the coupler's angle relative to the rocker at C (the
    point constraint's free rotation), wrapped to (-pi, pi]; margin = |sin(angle_c)|.
    points: 'A', 'B', 'C', 'D', 'X' -> (x, z) in m.
    """

    p: float
    q: float
    s: float
    angle_c: float
    margin: float
    points: dict


def fork_pose(p: float, bar: FourBar = None, branch: int = None) -> ForkPose:
    """The ``ForkPose`` of ``bar`` (default FORK) on ``branch`` (default FORK_BRANCH) at
    input p (rad); raises FourBarError where the loop cannot close."""
    bar = FORK if bar is None else bar
    branch = FORK_BRANCH if branch is None else branch
    q, s = bar.closed_form(p, branch)
    names = ('A', 'B', 'C', 'D', 'X')
    return ForkPose(p=float(p), q=q, s=s, angle_c=float(_wrap(p + q - s)),
                    margin=bar.singularity_margin(p, q, s),
                    points=dict(zip(names, bar.points(p, q, s))))


def nominal_input(bar: FourBar = None, branch: int = None, p_range=None,
                  droop: float = 0.1) -> float:
    """The standing input p0 (rad): where X is ``droop`` of the stroke above the bottom of
    the stroke over ``p_range`` (default FORK_RANGE), so the wheel can rise (1 - droop) of the
    stroke over an obstacle and drop ``droop`` of it into a dip."""
    bar = FORK if bar is None else bar
    branch = FORK_BRANCH if branch is None else branch
    lo, hi = FORK_RANGE if p_range is None else p_range
    z = bar.coupler_curve(np.array([lo, hi]), branch)[:, 1]
    bottom, target = (hi, lo) if z[1] < z[0] else (lo, hi)
    height = z.min() + droop * abs(z[1] - z[0])
    return float(brentq(lambda p: bar.coupler_curve(p, branch)[0, 1] - height, bottom,
                        target, xtol=1e-12))


def stops(bar: FourBar = None, branch: int = None, p_range=None, p0: float = None,
          droop: float = None) -> dict:
    """The mechanical stops of ``bar`` (default FORK) on ``branch`` with the stroke
    ``p_range`` (default FORK_RANGE), standing at ``p0`` (default ``nominal_input`` over the
    stroke): at the stroke's top end, and ``droop`` (rad, default FORK_DROOP) past its bottom
    end, where the wheel is lowest relative to the chassis. Angles in rad:

    * 'p_min', 'p_max': the input limits;
    * 'angle_c_at_p_min', 'angle_c_at_p_max', 'angle_c_range': what they mean at C, the range
      of angle_c = p + q - s between them (a stop at C holding angle_c inside it does the
      same), and 'min_margin' the least |sin(angle_c)| inside;
    * 'from_p0': per joint ('A': p, 'B': q, 'D': s) the (min, max) of its angle minus its
      angle at p0 over the stroke, unwrapped: the joint limits of a tree whose joint zeros
      are the standing pose (q passes +-pi on FORK's stroke, so absolute limits would wrap);
    * 'singular_inputs': where the loop folds (none for a crank that turns fully).
    """
    bar = FORK if bar is None else bar
    branch = FORK_BRANCH if branch is None else branch
    lo, hi = FORK_RANGE if p_range is None else p_range
    p0 = nominal_input(bar, branch, (lo, hi)) if p0 is None else p0
    droop = FORK_DROOP if droop is None else float(droop)
    z = bar.coupler_curve(np.array([lo, hi]), branch)[:, 1]
    if z[1] < z[0]:        # the wheel is lowest at hi
        hi += droop
    else:
        lo -= droop
    p = np.linspace(lo, hi, 401)
    q, s = bar.closed_form(p, branch)
    q0, s0 = bar.closed_form(p0, branch)
    angle_c = _wrap(p + q - s)
    span = {}
    for name, values, zero in (('A', p, p0), ('B', q, q0), ('D', s, s0)):
        rel = _wrap(np.unwrap(values) - zero)
        rel = np.unwrap(rel)
        span[name] = (float(rel.min()), float(rel.max()))
    return {'p_min': float(lo), 'p_max': float(hi),
            'angle_c_at_p_min': float(angle_c[0]), 'angle_c_at_p_max': float(angle_c[-1]),
            'angle_c_range': (float(angle_c.min()), float(angle_c.max())),
            'min_margin': float(np.min(np.abs(np.sin(angle_c)))),
            'from_p0': span,
            'singular_inputs': tuple(float(v) for v in bar.singular_inputs())}


# -- the figure -------------------------------------------------------------------------------
def _full_curve(bar: FourBar, branch: int, around: float, n: int = 721) -> tuple:
    """X over the whole feasible range containing ``around``: (on ``branch``, on the other),
    each n x 2; for a fully turning crank both over a full turn."""
    lo, hi = bar.feasible_range(around)
    if not math.isfinite(lo):
        lo, hi = around - math.pi, around + math.pi
    eps = 1e-9 * (hi - lo)
    p = np.linspace(lo + eps, hi - eps, n)
    return bar.coupler_curve(p, branch), bar.coupler_curve(p, -branch)


def plot(path, design: ForkDesign = None) -> Path:
    """Draw the fork's coupler curve over its whole feasible range, the stroke, the seed's
    input range and the mechanism at the top, the standing pose and the bottom of the
    stroke, and the horizontal deviation over the stroke; write a PNG to ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    if design is None:
        design = ForkDesign(bar=FORK, branch=FORK_BRANCH, p_range=FORK_RANGE,
                            figures=stroke_figures(FORK, FORK_RANGE, FORK_BRANCH),
                            envelope=FORK.envelope(np.linspace(*FORK_RANGE, 401), FORK_BRANCH))
    bar, branch, (lo, hi), fig_ = design.bar, design.branch, design.p_range, design.figures
    p0 = nominal_input(bar, branch, design.p_range)
    fig, (ax, dev) = plt.subplots(1, 2, figsize=(13.0, 6.5),
                                  gridspec_kw={'width_ratios': [1.6, 1.0]})
    this, other = _full_curve(bar, branch, 0.5 * (lo + hi))
    whole = 'feasible range' if bar.singular_inputs().size else 'a full turn of p'
    ax.plot(*this.T, color='tab:blue', lw=1.0, label=f'X, branch {branch:+d}, {whole}')
    ax.plot(*other.T, color='0.6', lw=1.0, ls='--', label=f'X, branch {-branch:+d}')
    p = np.linspace(lo, hi, 401)
    stroke = bar.coupler_curve(p, branch)
    ax.plot(*stroke.T, color='tab:red', lw=3.0,
            label=f'stroke {math.degrees(lo):.0f}..{math.degrees(hi):.0f} deg: '
                  f'{fig_.stroke * 1e3:.0f} mm, straightness {fig_.straightness * 1e3:.1f} mm')
    seed = np.linspace(*SEED_RANGE, 101)
    if np.all(bar.closes(seed)):
        ax.plot(*bar.coupler_curve(seed, branch).T, color='tab:orange', lw=5.0, alpha=0.6,
                label='seed range -110..-90 deg')
    ax.axvline(fig_.x_line, color='tab:red', lw=0.6, ls=':')
    colours = ('tab:green', 'k', 'tab:purple')
    for pk, colour in zip((hi, p0, lo), colours):
        pose = fork_pose(pk, bar, branch)
        a, b, c, d, x = (pose.points[k] for k in 'ABCDX')
        ax.plot([a[0], b[0], x[0]], [a[1], b[1], x[1]], color=colour, lw=2.0)
        ax.plot([d[0], c[0]], [d[1], c[1]], color=colour, lw=2.0,
                label=f'p = {math.degrees(pk):.1f} deg')
        ax.plot(*np.array([a, b, c, d]).T, 'o', color=colour, ms=4)
        ax.add_patch(plt.Circle(x, 0.5 * WHEEL_DIAMETER, fill=False, color=colour, ls='--'))
    for name, pt in fork_pose(p0, bar, branch).points.items():
        ax.annotate(name, pt, textcoords='offset points', xytext=(5, 5))
    x0, x1, z0, z1 = design.envelope
    ax.add_patch(plt.Rectangle((x0, z0), x1 - x0, z1 - z0, fill=False, color='0.4', lw=0.6,
                               ls='-.'))
    ax.set_aspect('equal')
    ax.set_xlabel('x forward (m), fork frame: A at the origin, D above A')
    ax.set_ylabel('z up (m)')
    ax.set_title(f'four-bar fork a1..a4 = {bar.a1:.4f}, {bar.a2:.4f}, {bar.a3:.4f}, '
                 f'{bar.a4:.4f} m, BX = {bar.ratio:g} BC; wheels dashed', fontsize=10)
    ax.legend(fontsize=7, loc='upper center', bbox_to_anchor=(0.5, -0.12), ncol=3)
    ax.grid(alpha=0.3)
    dev.plot(np.degrees(p), (stroke[:, 0] - fig_.x_line) * 1e3, color='tab:red')
    dev.set_ylabel('X_x - x_line (mm), red', color='tab:red')
    dev.axvspan(*np.degrees(SEED_RANGE), color='tab:orange', alpha=0.2)
    dev.set_xlabel('input p (deg); orange: the seed range')
    dev.grid(alpha=0.3)
    q, s = bar.closed_form(p, branch)
    margin = dev.twinx()
    margin.plot(np.degrees(p), np.abs(np.sin(p + q - s)), color='tab:blue')
    margin.axhline(MARGIN, color='tab:blue', lw=0.8, ls=':')
    margin.set_ylim(0.0, 1.05)
    margin.set_ylabel('margin |sin(p+q-s)|, blue (dotted: the limit)', color='tab:blue')
    dev.set_title(f'over the stroke: straightness {fig_.straightness * 1e3:.2f} mm, path tilt '
                  f'<= {math.degrees(fig_.path_tilt):.1f} deg', fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def summary(design: ForkDesign = None) -> str:
    """The design, its figures, the standing pose and the stops, as text (m, deg)."""
    if design is None:
        design = ForkDesign(bar=FORK, branch=FORK_BRANCH, p_range=FORK_RANGE,
                            figures=stroke_figures(FORK, FORK_RANGE, FORK_BRANCH),
                            envelope=FORK.envelope(np.linspace(*FORK_RANGE, 401), FORK_BRANCH))
    bar, f = design.bar, design.figures
    p0 = nominal_input(bar, design.branch, design.p_range)
    pose = fork_pose(p0, bar, design.branch)
    stop = stops(bar, design.branch, design.p_range)
    deg = math.degrees
    lines = [f'lengths a1 a2 a3 a4 = {bar.a1:.4f} {bar.a2:.4f} {bar.a3:.4f} {bar.a4:.4f} m, '
             f'BX = {bar.ratio:g} BC, branch {design.branch:+d}',
             f'stroke range p = {deg(design.p_range[0]):.2f} .. {deg(design.p_range[1]):.2f} deg',
             f'stroke {f.stroke:.4f} m, straightness {f.straightness * 1e3:.2f} mm '
             f'({100 * f.straightness_ratio:.2f} %), line deviation '
             f'{f.line_deviation * 1e3:.2f} mm at {deg(f.line_tilt):.2f} deg from vertical, '
             f'path tilt <= {deg(f.path_tilt):.2f} deg, margin >= {f.min_margin:.3f}',
             'envelope x {:.4f} .. {:.4f}, z {:.4f} .. {:.4f} m'.format(*design.envelope),
             f'p0 = {deg(p0):.2f} deg: q = {deg(pose.q):.2f}, s = {deg(pose.s):.2f}, '
             f'angle at C = {deg(pose.angle_c):.2f} deg, margin {pose.margin:.3f}']
    lines += [f'  {k} = ({v[0]: .4f}, {v[1]: .4f}) m' for k, v in pose.points.items()]
    singular = ', '.join(f'{deg(v):.2f} deg' for v in stop['singular_inputs'])
    joints = '; '.join(f'{k} {deg(a):+.2f} .. {deg(b):+.2f}' for k, (a, b) in
                       stop['from_p0'].items())
    lines += [f"stops p = {deg(stop['p_min']):.2f} .. {deg(stop['p_max']):.2f} deg; angle at C "
              f"{deg(stop['angle_c_at_p_min']):.2f} .. {deg(stop['angle_c_at_p_max']):.2f} deg; "
              f"singular inputs: {singular or 'none (the crank turns fully)'}",
              f'joint limits from the standing pose (deg): {joints}']
    return '\n'.join(lines)


def main(argv=None) -> int:
    """``python -m rover_control.vehicles.four_bar [--plot PNG] [--search N]``: print the
    chosen fork (or, with --search, the result of N Halton starts), draw it with --plot."""
    parser = argparse.ArgumentParser(prog='four_bar', description=__doc__.splitlines()[0])
    parser.add_argument('--plot', help='write the figure to this PNG (docs/four_bar_fork.png)')
    parser.add_argument('--search', type=int, default=0,
                        help='run design_fork from this many Halton starts (slow)')
    args = parser.parse_args(argv)
    design = design_fork(starts=args.search) if args.search else None
    print(summary(design))
    if args.plot:
        print(f'wrote {plot(args.plot, design)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
