"""Terrains for the plant: a course of features laid out along +x, built as pybullet bodies.

A course is a comma-separated list of features, each ``kind:arg:arg``, placed one after another
from the rover's start point (x = 0, where base_link starts); a 3 m level run-up lies behind it
and a 3 m level run-out after the last feature. Lengths in m, angles in degrees:

    flat:L                      level ground for L metres
    slope:DEG:L                 a constant incline of DEG degrees (|DEG| < 85) over L metres of x
    step:H                      a vertical step of H metres (negative: a step down)
    ditch:DEPTH:WIDTH           a flat-bottomed ditch with vertical walls
    rough:L:AMP:WAVELENGTH[:SEED]   random rough ground, peak height AMP, smallest bumps about
                                WAVELENGTH long, tapered into the level ground at both ends
    hills:L:AMP:WAVELENGTH[:SEED[:ROLL_DEG]]   fully 3D ground: crossing plane waves plus a
                                lateral tilt, so the surface slopes about x and y
    bspline:NAME_OR_PATH        a bicubic B-spline patch (``rover_control.model.bspline_terrain``;
                                NAME: a file of ``config/terrains/`` without ``.yaml``, else a
                                path): its x-start at the current x, its heights added to the
                                current z; the course goes on from its x-end. Across the width,
                                y outside the patch's y-bounds takes the height at the nearest
                                bound (y clamped), so the patch is always full width (the
                                surface may kink at those bounds)

Example: ``flat:1.0,ditch:0.032:0.073,flat:1.0,step:0.1,flat:1.0,slope:30:1.5``.

Ground per feature: ``kind:args@GROUND`` gives a feature its own ground, ``rigid`` or a soil
preset (``rover_control.contact.soils``); a feature without one has the plant's ``ground``.
A step's wall belongs to the piece after it, so ``flat:0.4,step:0.1,flat:0.3@rigid`` is a
rigid curb rising from the default ground. Example: ``flat:1,slope:5:2@lete_sand`` is a sand
slope after a run-up of the plant's ground.

Level and sloped pieces are boxes (exact planes and exact vertical walls); rough, hills and
bspline are heightfields with ``resolution`` spacing (a bspline patch's spacing along x is its
length divided evenly, closest to ``resolution``; the triangulated heightfield departs from the
spline by about resolution^2 |curvature| / 8). ``Terrain.height(x, y)`` gives the surface the
bodies make (tests check it against pybullet ray casts).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

RUN_UP = 3.0      # m of level ground behind the start
RUN_OUT = 3.0     # m of level ground after the last feature
THICKNESS = 0.5   # m, depth of the terrain boxes below their top face
_KINDS = {'flat': (1, 1), 'slope': (2, 2), 'step': (1, 1), 'ditch': (2, 2),
          'rough': (3, 4), 'hills': (3, 5), 'bspline': (1, 1)}


class TerrainError(ValueError):
    """A course string or terrain parameter is malformed; the message says which part."""


@dataclass(frozen=True)
class Segment:
    """A straight piece of the x-profile from (x0, z0) to (x1, z1), m, full width."""

    x0: float
    z0: float
    x1: float
    z1: float
    ground: Optional[str] = None     # None: the plant's ground

    @property
    def angle(self) -> float:
        """Incline, rad (positive rising in +x)."""
        return math.atan2(self.z1 - self.z0, self.x1 - self.x0)


@dataclass(frozen=True)
class Patch:
    """A heightfield over x in [x0, x0 + (nx-1) dx], y in [-(ny-1) dy / 2, +(ny-1) dy / 2].

    heights[i, j] is the surface height (m) at x0 + i dx, y = -half_width + j dy.
    """

    x0: float
    dx: float
    dy: float
    heights: np.ndarray
    ground: Optional[str] = None     # None: the plant's ground

    @property
    def x1(self) -> float:
        return self.x0 + (self.heights.shape[0] - 1) * self.dx

    @property
    def half_width(self) -> float:
        return (self.heights.shape[1] - 1) * self.dy / 2.0

    def height(self, x: float, y: float) -> float:
        """Surface height at (x, y) on pybullet's triangulation (m)."""
        fi = (x - self.x0) / self.dx
        fj = (y + self.half_width) / self.dy
        nx, ny = self.heights.shape
        i = int(min(max(math.floor(fi), 0), nx - 2))
        j = int(min(max(math.floor(fj), 0), ny - 2))
        u, v = fi - i, fj - j
        h = self.heights
        # Bullet splits each cell along the (i+1, j)-(i, j+1) diagonal (checked by ray casts).
        if u + v <= 1.0:
            return float(h[i, j] + u * (h[i + 1, j] - h[i, j]) + v * (h[i, j + 1] - h[i, j]))
        return float(h[i + 1, j + 1] + (1.0 - u) * (h[i, j + 1] - h[i + 1, j + 1])
                     + (1.0 - v) * (h[i + 1, j] - h[i + 1, j + 1]))


def _floats(parts, kind, lo, hi):
    if not lo <= len(parts) <= hi:
        raise TerrainError(f'{kind} takes {lo}..{hi} arguments, got {len(parts)}')
    try:
        vals = [float(p) for p in parts]
    except ValueError as exc:
        raise TerrainError(f'{kind}: {exc}') from None
    if not all(math.isfinite(v) for v in vals):
        raise TerrainError(f'{kind}: arguments must be finite')
    return vals


def parse_course(course: str, grounds: bool = False) -> list:
    """``'flat:1,step:0.1'`` -> ``[('flat', [1.0]), ('step', [0.1])]``; TerrainError if bad.
    With ``grounds``, triples with each feature's ground (None: the plant's). A bspline
    feature's argument stays a string (``('bspline', ['saddle'])``); its file is loaded here,
    so that a missing or malformed one is refused with the course."""
    from rover_control.contact import GROUNDS
    out = []
    for item in (s.strip() for s in course.split(',')):
        if not item:
            continue
        item, _, ground = item.partition('@')
        if _ and ground not in GROUNDS:
            raise TerrainError(f'unknown ground {ground!r} in {item}@{ground}; one of '
                               f'{list(GROUNDS)}')
        kind, *args = item.split(':')
        if kind not in _KINDS:
            raise TerrainError(f'unknown feature {kind!r} in {item!r}; one of {sorted(_KINDS)}')
        if kind == 'bspline':
            name = item.partition(':')[2]       # a path may hold ':'
            _bspline(name, item)
            out.append((kind, [name], ground or None) if grounds else (kind, [name]))
            continue
        vals = _floats(args, kind, *_KINDS[kind])
        length_arg = {'flat': 0, 'slope': 1, 'rough': 0, 'hills': 0}.get(kind)
        if length_arg is not None and vals[length_arg] <= 0:
            raise TerrainError(f'{item!r}: length must be positive')
        if kind == 'slope' and not -85.0 < vals[0] < 85.0:
            raise TerrainError(f'{item!r}: slope must be within (-85, 85) degrees; steeper is '
                               'a step')
        if kind == 'ditch' and (vals[0] <= 0 or vals[1] <= 0):
            raise TerrainError(f'{item!r}: ditch depth and width must be positive')
        if kind in ('rough', 'hills') and (vals[1] < 0 or vals[2] <= 0):
            raise TerrainError(f'{item!r}: amplitude >= 0 and wavelength > 0 required')
        out.append((kind, vals, ground or None) if grounds else (kind, vals))
    if not out:
        raise TerrainError('empty course')
    return out


def _bspline(name: str, item: str):
    """The BSplineTerrain of feature ``item`` (argument ``name``); TerrainError if bad."""
    from rover_control.model.bspline_terrain import load_terrain
    if not name:
        raise TerrainError(f'{item!r}: bspline takes a terrain name or path')
    try:
        return load_terrain(name)
    except ValueError as exc:
        raise TerrainError(f'{item!r}: {exc}') from None


def named_course(kind: str, feature_x: float = 1.0, slope_deg: float = 20.0,
                 slope_length: float = 4.0, step_height: float = 0.10,
                 ditch_depth: float = 0.032, ditch_width: float = 0.073,
                 rough_amplitude: float = 0.04, rough_wavelength: float = 0.3,
                 rough_length: float = 4.0, seed: int = 0, course: str = '') -> str:
    """Course string for a named terrain; the obstacle starts ``feature_x`` m ahead of the start.

    kind: flat | slope | step | ditch | rough | hills | course (then ``course`` is used as is).
    """
    fx = f'flat:{feature_x:g},' if feature_x > 0 else ''
    if kind == 'flat':
        return 'flat:30'
    if kind == 'slope':
        return f'{fx}slope:{slope_deg:g}:{slope_length:g}'
    if kind == 'step':
        return f'{fx}step:{step_height:g},flat:4'
    if kind == 'ditch':
        return f'{fx}ditch:{ditch_depth:g}:{ditch_width:g},flat:4'
    if kind == 'rough':
        return f'{fx}rough:{rough_length:g}:{rough_amplitude:g}:{rough_wavelength:g}:{seed:d}'
    if kind == 'hills':
        return (f'{fx}hills:{rough_length:g}:{2.5 * rough_amplitude:g}:'
                f'{max(rough_wavelength * 4.0, 0.8):g}:{seed:d}:8')
    if kind == 'course':
        if not course:
            raise TerrainError("terrain 'course' needs a course string")
        return course
    raise TerrainError(f'unknown terrain {kind!r}; one of flat, slope, step, ditch, rough, '
                       'hills, course')


def _taper(n: int, dx: float, ramp: float = 0.3) -> np.ndarray:
    """Window that rises from 0 to 1 over ``ramp`` m at both ends (raised cosine)."""
    x = np.arange(n) * dx
    length = x[-1] if n > 1 else 0.0
    ramp = min(ramp, length / 2.0) if length > 0 else 1.0
    w = np.ones(n)
    for mask, d in ((x < ramp, x), (x > length - ramp, length - x)):
        w[mask] = 0.5 - 0.5 * np.cos(math.pi * d[mask] / ramp)
    return w


class Terrain:
    """The ground: a piecewise-linear x-profile (boxes) plus heightfield patches.

    Args:
        course: course string (see module docstring).
        width: lateral extent, m (y in [-width/2, width/2]).
        resolution: heightfield spacing, m.
        seed: default seed for random features without their own.
    """

    def __init__(self, course: str = 'flat:30', width: float = 4.0, resolution: float = 0.01,
                 seed: int = 0):
        if not width > 0.5:
            raise TerrainError(f'width must exceed 0.5 m, got {width}')
        if not 0.001 <= resolution <= 0.1:
            raise TerrainError(f'resolution must be within [0.001, 0.1] m, got {resolution}')
        self.course = course
        self.width = float(width)
        self.resolution = float(resolution)
        self.segments: list = []
        self.patches: list = []
        x, z = 0.0, 0.0
        self._level(-RUN_UP, z, 0.0, None)
        features = parse_course(course, grounds=True)
        for kind, vals, ground in features:
            if kind == 'flat':
                self._level(x, z, x + vals[0], ground)
                x += vals[0]
            elif kind == 'slope':
                deg, length = vals
                z1 = z + length * math.tan(math.radians(deg))
                self.segments.append(Segment(x, z, x + length, z1, ground))
                x, z = x + length, z1
            elif kind == 'step':
                z += vals[0]
            elif kind == 'bspline':
                self.patches.append(self._bspline_patch(_bspline(vals[0], f'bspline:{vals[0]}'),
                                                        x, z, ground))
                x = self.patches[-1].x1
            elif kind == 'ditch':
                depth, ditch_w = vals
                self._level(x, z - depth, x + ditch_w, ground)
                x += ditch_w
            else:
                length, amp, wavelength = vals[:3]
                fseed = int(vals[3]) if len(vals) > 3 else seed
                roll = math.radians(vals[4]) if len(vals) > 4 else 0.0
                self.patches.append(self._patch(kind, x, z, length, amp, wavelength, fseed,
                                                roll, ground))
                x += self.patches[-1].x1 - x
        self._level(x, z, x + RUN_OUT, None)
        self.grounds = {g for _, _, g in features if g is not None}
        self.x_end = x + RUN_OUT

    def _level(self, x0, z, x1, ground):
        if x1 <= x0:
            return
        last = self.segments[-1] if self.segments else None
        if (last is not None and last.z0 == last.z1 == z and last.x1 == x0
                and last.ground == ground):
            # One box for coplanar level pieces: a seam would give wheels spurious edge contacts.
            self.segments[-1] = Segment(last.x0, z, x1, z, ground)
        else:
            self.segments.append(Segment(x0, z, x1, z, ground))

    def _patch(self, kind, x0, z, length, amp, wavelength, seed, roll, ground) -> Patch:
        res = self.resolution
        nx = int(round(length / res)) + 1
        ny = int(round(self.width / res)) + 1
        rng = np.random.default_rng(seed)
        xs = np.arange(nx) * res
        ys = np.arange(ny) * res - (ny - 1) * res / 2.0
        if kind == 'rough':
            from scipy.ndimage import gaussian_filter
            sigma = max(wavelength / (4.0 * res), 0.5)
            bumps = gaussian_filter(rng.standard_normal((nx, ny)), sigma, mode='wrap')
            peak = np.max(np.abs(bumps))
            bumps = bumps * (amp / peak) if peak > 0 else bumps
        else:  # hills: three crossing plane waves plus a lateral tilt
            gx, gy = np.meshgrid(xs, ys, indexing='ij')
            bumps = np.zeros((nx, ny))
            for _ in range(3):
                heading = rng.uniform(0.0, math.pi)
                k = 2.0 * math.pi / (wavelength * rng.uniform(0.8, 1.25))
                phase = rng.uniform(0.0, 2.0 * math.pi)
                bumps += np.sin(k * (math.cos(heading) * gx + math.sin(heading) * gy) + phase)
            bumps *= amp / 3.0
            bumps += math.tan(roll) * gy
        window = _taper(nx, res)[:, None]
        return Patch(x0=x0, dx=res, dy=res, heights=z + window * bumps, ground=ground)

    def _bspline_patch(self, spline, x0, z, ground) -> Patch:
        """Heightfield of B-spline terrain ``spline`` with its x-start at course x ``x0`` and
        its heights raised by ``z``; y clamped into the spline's bounds over the width."""
        sx0, sx1, _, _ = spline.bounds
        nx = max(int(round((sx1 - sx0) / self.resolution)), 1) + 1
        dx = (sx1 - sx0) / (nx - 1)
        ny = int(round(self.width / self.resolution)) + 1
        xs = np.minimum(sx0 + np.arange(nx) * dx, sx1)
        ys = np.arange(ny) * self.resolution - (ny - 1) * self.resolution / 2.0
        gx, gy = spline.clamp(*np.meshgrid(xs, ys, indexing='ij'))
        return Patch(x0=x0, dx=dx, dy=self.resolution, heights=z + spline.height(gx, gy),
                     ground=ground)

    # -- queries ------------------------------------------------------------------------------
    def height(self, x: float, y: float = 0.0) -> float:
        """Surface height at (x, y), m. Before the start of the run-up: the run-up's level."""
        for patch in self.patches:
            if patch.x0 <= x <= patch.x1 and abs(y) <= patch.half_width:
                return patch.height(x, y)
        best: Optional[float] = None
        for seg in self.segments:
            if seg.x0 <= x <= seg.x1:
                z = seg.z0 + (x - seg.x0) * (seg.z1 - seg.z0) / (seg.x1 - seg.x0)
                best = z if best is None else max(best, z)  # at a wall, the top of it
        if best is None:
            best = self.segments[0].z0 if x < self.segments[0].x0 else self.segments[-1].z1
        return best

    def profile_angle(self, x: float) -> float:
        """Incline of the x-profile at x, rad (0 on patches and steps)."""
        for seg in self.segments:
            if seg.x0 <= x < seg.x1:
                return seg.angle
        return 0.0

    # -- pybullet -----------------------------------------------------------------------------
    def build(self, client, friction: float = 1.0, default_ground: str = 'rigid') -> dict:
        """Create the terrain bodies in a pybullet client; returns {body id: its ground}
        (a feature's own, else ``default_ground``). A soil body's friction is 0 (the soil law
        gives the wheel forces; pybullet multiplies the two bodies' coefficients), a rigid
        one's ``friction``."""
        bodies = []
        grounds = []
        half_w = self.width / 2.0
        for seg in self.segments:
            length = math.hypot(seg.x1 - seg.x0, seg.z1 - seg.z0)
            a = seg.angle
            normal = np.array([-math.sin(a), 0.0, math.cos(a)])
            top = np.array([(seg.x0 + seg.x1) / 2.0, 0.0, (seg.z0 + seg.z1) / 2.0])
            centre = top - normal * THICKNESS / 2.0
            shape = client.createCollisionShape(
                client.GEOM_BOX, halfExtents=[length / 2.0, half_w, THICKNESS / 2.0])
            visual = client.createVisualShape(
                client.GEOM_BOX, halfExtents=[length / 2.0, half_w, THICKNESS / 2.0],
                rgbaColor=[0.55, 0.5, 0.45, 1.0])
            quat = client.getQuaternionFromEuler([0.0, -a, 0.0])
            bodies.append(client.createMultiBody(0, shape, visual, centre.tolist(), quat))
            grounds.append(seg.ground or default_ground)
        for patch in self.patches:
            h = patch.heights
            nx, ny = h.shape
            lo, hi = float(h.min()), float(h.max())
            # pybullet's heightfield: data index i + j * rows with i along x; the shape is
            # centred on the body origin in x, y and on (min + max) / 2 in z.
            data = h.T.reshape(-1).tolist()
            shape = client.createCollisionShape(
                client.GEOM_HEIGHTFIELD, meshScale=[patch.dx, patch.dy, 1.0],
                heightfieldData=data, numHeightfieldRows=nx, numHeightfieldColumns=ny)
            centre = [patch.x0 + (nx - 1) * patch.dx / 2.0, 0.0, (lo + hi) / 2.0]
            bodies.append(client.createMultiBody(0, shape, -1, centre, [0, 0, 0, 1]))
            grounds.append(patch.ground or default_ground)
        for body, ground in zip(bodies, grounds):
            mu = friction if ground == 'rigid' else 0.0
            client.changeDynamics(body, -1, lateralFriction=mu, rollingFriction=0.0,
                                  spinningFriction=0.0, restitution=0.0)
        return dict(zip(bodies, grounds))
