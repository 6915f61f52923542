"""B-spline terrain: a smooth ground surface z(x, y) whose normals and curvatures are exact.

Seed 001 (Ben Amar et al. 1993, section on terrain geometry) represents the ground by
second-order continuous B-spline patches, each a bicubic spline over control points, so that the
normal and tangent vectors at a wheel-ground contact point follow from the surface directly, as
the kinestatic analysis needs. ``BSplineTerrain`` is such a surface: the bicubic (degree 3 in x
and in y) interpolating spline through a grid of heights (``GridSpline``: scipy's
``make_interp_spline`` along each axis, evaluated as an ``NdBSpline``). It passes through every
grid height; its ends are not-a-knot (a polynomial of degree <= 3 in each of x and y is
reproduced exactly), or, with ``level_x_ends`` (the default for generated terrains, and a file
key), clamped in x: dz/dx = 0 along both x-end edges, so a patch meets the level ground of a
course before and after it without a crease (with free ends the generated saddle met it at a
slope of 0.087 and the random patch at 0.83). It is C2, so height, gradient, normal and
curvature are continuous.

Frame and units: the terrain frame is the world frame of the plant (REP 103: x forward, y left,
z up); lengths in m, angles in rad. ``heights[i, j]`` is z at (x0 + i dx, y0 + j dy).

Queries (``height``, ``gradient``, ``normal``, ``curvature``) take scalars or arrays (broadcast
together) and raise ``ValueError`` outside ``bounds``; ``clamp`` moves points into the bounds
for a caller that samples a larger area (the plant's course builder does, over its width).

File format (YAML, ``config/terrains/<name>.yaml``; ``load_terrain``)::

    name: saddle                     # optional, default the file's stem
    description: free text           # optional
    spacing: [0.25, 0.25]            # dx, dy of the grid, m (> 0)
    origin: [0.0, -1.5]              # x0, y0, m; optional, default x0 = 0 and the grid
                                     # centred on y = 0
    heights: [[...], ...]            # rows along x, columns along y, m; at least 4 x 4
    level_x_ends: false              # optional: true clamps dz/dx = 0 at both x-ends (default
                                     # true for a generator, false for heights)
    # or, instead of heights, a deterministic generator:
    generator: {kind: saddle, size: [3.0, 3.0], amplitude: 0.15, ramp: 0.75}
    generator: {kind: valley_ridge, size: [3.0, 3.0], depth: 0.1, valley_width: 0.8,
                ridge_height: 0.08, ridge_width: 0.3, ramp: 0.5}
    generator: {kind: random, nx: 13, ny: 13, amplitude: 0.08, seed: 3}

Generators (every one is 0 along the first and last grid rows, x = x0 and x = x_max, so that a
level run-up meets the patch level):

    saddle          z = A' (u^2 - v^2) w(x), u = (x - xc) / (Lx / 2), v = (y - yc) / (Ly / 2),
                    w a raised-cosine taper from 0 to 1 over ``ramp`` m at both x-ends, A'
                    chosen so that max |z| on the grid is ``amplitude``
    valley_ridge    z = (-depth exp(-(y - yc)^2 / valley_width^2)
                         + ridge_height exp(-(x - xc)^2 / ridge_width^2)) w(x): a valley along
                    x with a ridge across it at mid-length
    random          uniform random heights on an nx x ny grid (``numpy.random.default_rng(seed)``),
                    the first three and last three rows 0 and a raised-cosine taper over
                    ``ramp`` m (default 0.75) inside them, scaled to max |z| = ``amplitude``
                    (the interpolating spline overshoots between zero rows next to a full
                    random row: with two zero rows and no taper it rose 42 mm between them)

``size`` is the patch's extent [Lx, Ly], m (the grid has round(L / spacing) + 1 points).
Malformed files raise ``TerrainFileError`` (a ValueError) naming the file and the key.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple, Union

import numpy as np
from scipy.interpolate import make_interp_spline, NdBSpline
import yaml

from rover_control.model.resources import terrain_path

MIN_POINTS = 4          # a bicubic interpolating spline needs at least 4 points per direction
_RANDOM_ZERO_ROWS = 3   # rows at z = 0 at each x-end of a random patch
GENERATORS = ('saddle', 'valley_ridge', 'random')


class TerrainFileError(ValueError):
    """A terrain file is missing or malformed; the message names the file and the key."""


class Curvature(NamedTuple):
    """Second derivatives of z(x, y) (1/m) and the surface's mean and Gaussian curvature."""

    zxx: np.ndarray
    zxy: np.ndarray
    zyy: np.ndarray
    mean: np.ndarray        # H, 1/m (positive where the surface is concave up, like a valley)
    gaussian: np.ndarray    # K, 1/m^2 (negative on a saddle)


class GridSpline:
    """The bicubic tensor-product B-spline through a grid of heights.

    Along each axis the interpolating cubic spline of ``scipy.interpolate.make_interp_spline``
    (not-a-knot ends, as RectBivariateSpline with s=0), or along x with clamped ends
    (``level_x_ends``: dz/dx = 0 along both x-end edges, so a patch meets the level ground
    before and after it without a crease); the coefficients along x become the data along y,
    so the tensor product passes through every grid height. Evaluated by
    ``scipy.interpolate.NdBSpline``; ``ev(x, y, dx, dy)`` as RectBivariateSpline's (no bounds
    check: ``BSplineTerrain`` checks).
    """

    def __init__(self, xs: np.ndarray, ys: np.ndarray, heights: np.ndarray,
                 level_x_ends: bool = False):
        along_x = make_interp_spline(xs, heights, k=3, axis=0,
                                     bc_type='clamped' if level_x_ends else None)
        along_y = make_interp_spline(ys, along_x.c, k=3, axis=1)    # its c: (y, x) coefficients
        self._nd = NdBSpline((along_x.t, along_y.t), np.moveaxis(along_y.c, 0, 1), 3)

    def ev(self, x, y, dx: int = 0, dy: int = 0) -> np.ndarray:
        """d^(dx+dy) z / dx^dx dy^dy at the points (x, y) (arrays of one shape), m^(1-dx-dy)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        pts = np.stack([x.ravel(), y.ravel()], axis=-1)
        return self._nd(pts, nu=(dx, dy)).reshape(x.shape)


class BSplineTerrain:
    """Bicubic interpolating B-spline surface z(x, y) through a grid of heights.

    Args:
        heights: (nx, ny) array, m; heights[i, j] is z at (x0 + i dx, y0 + j dy). nx, ny >= 4.
        dx, dy: grid spacing, m (> 0).
        x0, y0: position of heights[0, 0], m.
        name, description: labels (from the file).
    """

    def __init__(self, heights, dx: float, dy: float, x0: float = 0.0, y0: float = 0.0,
                 name: str = '', description: str = '', level_x_ends: bool = False):
        h = np.asarray(heights, dtype=float)
        if h.ndim != 2 or min(h.shape) < MIN_POINTS:
            raise ValueError(f'heights must be a 2-D grid of at least {MIN_POINTS} x '
                             f'{MIN_POINTS} points, got shape {h.shape}')
        if not np.all(np.isfinite(h)):
            raise ValueError('heights must be finite')
        if not (math.isfinite(dx) and math.isfinite(dy) and dx > 0 and dy > 0):
            raise ValueError(f'spacing must be positive, got ({dx}, {dy})')
        self.heights = h
        self.dx, self.dy = float(dx), float(dy)
        self.x0, self.y0 = float(x0), float(y0)
        self.name, self.description = name, description
        nx, ny = h.shape
        self.xs = self.x0 + np.arange(nx) * self.dx
        self.ys = self.y0 + np.arange(ny) * self.dy
        self.level_x_ends = bool(level_x_ends)
        self.spline = GridSpline(self.xs, self.ys, h, self.level_x_ends)

    @property
    def bounds(self) -> tuple:
        """(x_min, x_max, y_min, y_max) of the surface, m."""
        return (float(self.xs[0]), float(self.xs[-1]), float(self.ys[0]), float(self.ys[-1]))

    def clamp(self, x, y) -> tuple:
        """(x, y) moved into ``bounds`` (arrays, broadcast together)."""
        x0, x1, y0, y1 = self.bounds
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return np.clip(x, x0, x1), np.clip(y, y0, y1)

    def _inside(self, x, y) -> tuple:
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        x0, x1, y0, y1 = self.bounds
        tol = 1e-9 * max(1.0, abs(x0), abs(x1), abs(y0), abs(y1))   # rounding of the caller
        bad = ~((x >= x0 - tol) & (x <= x1 + tol) & (y >= y0 - tol) & (y <= y1 + tol))
        if np.any(bad):
            k = np.flatnonzero(bad)[0]
            raise ValueError(f'terrain {self.name!r}: point ({x.flat[k]:g}, {y.flat[k]:g}) '
                             f'is outside its bounds x in [{x0:g}, {x1:g}], '
                             f'y in [{y0:g}, {y1:g}] m')
        return np.clip(x, x0, x1), np.clip(y, y0, y1)

    def _ev(self, x, y, ddx: int = 0, ddy: int = 0):
        x, y = self._inside(x, y)
        out = self.spline.ev(x.ravel(), y.ravel(), dx=ddx, dy=ddy).reshape(x.shape)
        return float(out) if out.ndim == 0 else out

    def height(self, x, y):
        """Surface height z(x, y), m (float for scalar input, else an array)."""
        return self._ev(x, y)

    def gradient(self, x, y) -> tuple:
        """(dz/dx, dz/dy) at (x, y), dimensionless (slopes)."""
        return self._ev(x, y, 1, 0), self._ev(x, y, 0, 1)

    def normal(self, x, y) -> np.ndarray:
        """Unit upward surface normal (-zx, -zy, 1) / sqrt(1 + zx^2 + zy^2); shape (..., 3)."""
        zx, zy = self.gradient(x, y)
        zx, zy = np.asarray(zx), np.asarray(zy)
        n = np.stack([-zx, -zy, np.ones_like(zx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def curvature(self, x, y) -> Curvature:
        """Second derivatives zxx, zxy, zyy (1/m) and the curvatures of the graph z(x, y):

            K = (zxx zyy - zxy^2) / (1 + zx^2 + zy^2)^2                                  (1/m^2)
            H = ((1 + zy^2) zxx - 2 zx zy zxy + (1 + zx^2) zyy) / (2 (1 + zx^2 + zy^2)^1.5) (1/m)

        H is the mean curvature with respect to the upward normal (positive in a valley)."""
        zx, zy = (np.asarray(g) for g in self.gradient(x, y))
        zxx = np.asarray(self._ev(x, y, 2, 0))
        zxy = np.asarray(self._ev(x, y, 1, 1))
        zyy = np.asarray(self._ev(x, y, 0, 2))
        g = 1.0 + zx ** 2 + zy ** 2
        gaussian = (zxx * zyy - zxy ** 2) / g ** 2
        mean = ((1.0 + zy ** 2) * zxx - 2.0 * zx * zy * zxy + (1.0 + zx ** 2) * zyy) / (
            2.0 * g ** 1.5)
        out = [zxx, zxy, zyy, mean, gaussian]
        if zxx.ndim == 0:
            out = [float(v) for v in out]
        return Curvature(*out)


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------

def _taper(xs: np.ndarray, ramp: float) -> np.ndarray:
    """Raised-cosine window over xs: 0 at both ends, 1 farther than ``ramp`` m from them."""
    d = np.minimum(xs - xs[0], xs[-1] - xs)
    ramp = min(ramp, (xs[-1] - xs[0]) / 2.0)
    if ramp <= 0:
        return np.ones_like(xs)
    return np.where(d < ramp, 0.5 - 0.5 * np.cos(math.pi * np.clip(d, 0, ramp) / ramp), 1.0)


def _number(cfg: dict, key: str, where: str, default=None, positive: bool = False) -> float:
    if key not in cfg:
        if default is None:
            raise TerrainFileError(f'{where}: missing key {key!r}')
        return float(default)
    try:
        val = float(cfg[key])
    except (TypeError, ValueError):
        raise TerrainFileError(f'{where}: {key!r} must be a number, got {cfg[key]!r}') from None
    if not math.isfinite(val) or (positive and val <= 0):
        raise TerrainFileError(f'{where}: {key!r} must be '
                               f'{"positive" if positive else "finite"}, got {cfg[key]!r}')
    return val


def _pair(cfg: dict, key: str, where: str, positive: bool) -> tuple:
    val = cfg.get(key)
    if not isinstance(val, (list, tuple)) or len(val) != 2:
        raise TerrainFileError(f'{where}: {key!r} must be a pair [x, y] (m), got {val!r}')
    sub = {f'{key}[{k}]': v for k, v in enumerate(val)}
    return tuple(_number(sub, k, where, positive=positive) for k in sub)


def _grid(cfg: dict, where: str, spacing: tuple) -> tuple:
    """Grid coordinates (from 0) of a generator's ``size`` at ``spacing``."""
    lx, ly = _pair(cfg, 'size', where, positive=True)
    nx, ny = (int(round(n / d)) + 1 for n, d in zip((lx, ly), spacing))
    if min(nx, ny) < MIN_POINTS:
        raise TerrainFileError(f'{where}: generator size {[lx, ly]} at spacing {list(spacing)} '
                               f'gives a {nx} x {ny} grid; at least {MIN_POINTS} points are '
                               'needed in each direction')
    return np.arange(nx) * spacing[0], np.arange(ny) * spacing[1]


def _scaled(z: np.ndarray, amplitude: float) -> np.ndarray:
    peak = float(np.max(np.abs(z)))
    return z * (amplitude / peak) if peak > 0 else z


def _generate(gen, where: str, spacing: tuple) -> np.ndarray:
    """Heights grid of a ``generator`` entry."""
    if not isinstance(gen, dict):
        raise TerrainFileError(f'{where}: {"generator"!r} must be a mapping, got {gen!r}')
    kind = gen.get('kind')
    if kind not in GENERATORS:
        raise TerrainFileError(f'{where}: generator {"kind"!r} must be one of {GENERATORS}, '
                               f'got {kind!r}')
    where = f'{where}: generator {kind}'
    if kind == 'random':
        sub = {k: gen.get(k) for k in ('nx', 'ny', 'seed') if k in gen}
        nx, ny, seed = (int(_number(sub, k, where)) for k in ('nx', 'ny', 'seed'))
        if nx < 2 * _RANDOM_ZERO_ROWS + 1 or ny < MIN_POINTS + 1:
            raise TerrainFileError(f'{where}: nx must be at least {2 * _RANDOM_ZERO_ROWS + 1} '
                                   f'and ny at least {MIN_POINTS + 1}, got {nx} x {ny}')
        amp = _number(gen, 'amplitude', where)
        ramp = _number(gen, 'ramp', where, default=0.75)
        z = np.random.default_rng(seed).uniform(-1.0, 1.0, (nx, ny))
        lead = _RANDOM_ZERO_ROWS - 1
        xs = np.arange(nx) * spacing[0]
        w = _taper(xs[lead:nx - lead], ramp)
        z[:lead] = z[nx - lead:] = 0.0
        z[lead:nx - lead] *= w[:, None]
        return _scaled(z, amp)
    xs, ys = _grid(gen, where, spacing)
    ramp = _number(gen, 'ramp', where, default=0.5)
    gx, gy = np.meshgrid(xs - xs[-1] / 2.0, ys - ys[-1] / 2.0, indexing='ij')
    w = _taper(xs, ramp)[:, None]
    if kind == 'saddle':
        amp = _number(gen, 'amplitude', where)
        u, v = gx / (xs[-1] / 2.0), gy / (ys[-1] / 2.0)
        return _scaled((u ** 2 - v ** 2) * w, amp)
    depth = _number(gen, 'depth', where)
    valley_w = _number(gen, 'valley_width', where, positive=True)
    ridge_h = _number(gen, 'ridge_height', where)
    ridge_w = _number(gen, 'ridge_width', where, positive=True)
    return (-depth * np.exp(-(gy / valley_w) ** 2)
            + ridge_h * np.exp(-(gx / ridge_w) ** 2)) * w


def terrain_from_dict(cfg, where: str = '<terrain>') -> BSplineTerrain:
    """BSplineTerrain from a parsed terrain file (see the module docstring); ``where`` names
    the file in error messages."""
    if not isinstance(cfg, dict):
        raise TerrainFileError(f'{where}: a terrain file must be a mapping, got {cfg!r}')
    spacing = _pair(cfg, 'spacing', where, positive=True)
    has_h, has_g = 'heights' in cfg, 'generator' in cfg
    if has_h == has_g:
        raise TerrainFileError(f'{where}: give exactly one of {"heights"!r} and '
                               f'{"generator"!r}')
    if has_h:
        rows = cfg['heights']
        if (not isinstance(rows, (list, tuple)) or not rows
                or not all(isinstance(r, (list, tuple)) for r in rows)
                or len({len(r) for r in rows}) != 1):
            raise TerrainFileError(f'{where}: {"heights"!r} must be a list of equally long '
                                   'rows (rows along x, columns along y)')
        try:
            h = np.array(rows, dtype=float)
        except (TypeError, ValueError):
            raise TerrainFileError(f'{where}: {"heights"!r} must hold numbers only') from None
        if not np.all(np.isfinite(h)):
            raise TerrainFileError(f'{where}: {"heights"!r} must be finite')
    else:
        h = _generate(cfg['generator'], where, spacing)
    if min(h.shape) < MIN_POINTS:
        raise TerrainFileError(f'{where}: {"heights"!r} is a {h.shape[0]} x {h.shape[1]} '
                               f'grid; at least {MIN_POINTS} points are needed in each '
                               'direction')
    if 'origin' in cfg:
        x0, y0 = _pair(cfg, 'origin', where, positive=False)
    else:
        x0, y0 = 0.0, -(h.shape[1] - 1) * spacing[1] / 2.0
    level = cfg.get('level_x_ends', has_g)
    if not isinstance(level, bool):
        raise TerrainFileError(f'{where}: {"level_x_ends"!r} must be true or false, got '
                               f'{level!r}')
    return BSplineTerrain(h, spacing[0], spacing[1], x0, y0,
                          name=str(cfg.get('name', Path(where).stem)),
                          description=str(cfg.get('description', '')), level_x_ends=level)


def load_terrain(name_or_path: Union[str, Path]) -> BSplineTerrain:
    """The terrain in file ``name_or_path``: a path to a YAML file, or a name of a file in
    ``config/terrains/`` (with or without ``.yaml``). TerrainFileError if missing or bad."""
    try:
        path = terrain_path(str(name_or_path))
    except FileNotFoundError as exc:
        raise TerrainFileError(f'terrain {str(name_or_path)!r}: file not found ({exc})') from None
    try:
        with open(path) as f:
            cfg = yaml.safe_load(f)
    except yaml.YAMLError as exc:
        raise TerrainFileError(f'{path}: not valid YAML ({exc})') from None
    return terrain_from_dict(cfg, str(path))
