"""Optimal wheel torques from the quasi-static contact-force model, solved with OSQP.

No rclpy here: ``rover_control.nodes.torque_optimizer_node`` wraps ``TorqueOptimizer``.

Units: forces N, torques N m, friction coefficients dimensionless. Inside the solver every
force is divided by the weight W = M |w| and every moment row by a length of the rover, so the
solver tolerances are relative to the weight.

The programmes (seed 000 section 5, eq. (32)-(36); seed 001 section 5)
-----------------------------------------------------------------------
Unknowns per wheel: normal force N_i, traction T_i, lateral force L_i
(``rover_control.optimization.quasi_static``). Every programme has

* equilibrium ``A x = b`` (the whole-rover wrench and the zero passive-joint moments),
* contact ``N_i >= 0`` (``N_i = 0`` for a wheel known to be off the ground),
* friction: seed 001's friction ellipse ``(T/mu)^2 + (L/(lambda mu))^2 <= N^2`` replaced by the
  inscribed polygon with K facets (``friction_facets``, a multiple of 4) whose vertices lie on
  the ellipse at angles 2 pi j / K, so pure traction and pure lateral force are exact and
  combined forces are conservative by at most cos(pi / K). Facet k: ``e_k . (T_i, L_i) <= mu
  N_i``. With L = 0 this is exactly seed 000's ``|T_i| <= mu_i N_i`` (eq. (35)).
* motor limits ``Gamma_min <= r T_i <= Gamma_max`` (eq. (36), signed).

The friction a wheel uses, ``friction_used_i``, is the polygon gauge
``max_k e_k . (T_i, L_i) / N_i`` (= |T_i| / N_i when L_i = 0): the smallest mu at which the wheel
holds. The required friction of a distribution is the largest of these.

Objectives (``objective``):

* ``min_traction_sum``: seed 000's linear programme ``min sum |T_i|`` (eq. (33)). Seed 000 has
  no lateral force (its non-holonomic assumption ``T_x ~ 0``), so its traction is the whole
  tangential force; in this 3D model the lateral forces are extra unknowns, and left free the
  LP buys traction with side forces at the friction limit (yaw and roll balanced by pushing
  wheels sideways), which no rover does. The LP therefore minimises the 1-norm of all
  tangential forces, ``sum |T_i| + lateral_weight * sum |L_i|`` (``lateral_weight`` = 1 by
  default; it is seed 000's LP whenever no lateral force is needed).
* ``min_power``: ``min sum Gamma_i^2 = r^2 sum T_i^2`` (+ ``lateral_weight`` r^2 ``sum L_i^2``),
  a QP.
* ``symmetry`` (a closure, not an objective; two-axle vehicles only): seed 001's symmetry
  assumptions determine the forces (``rover_control.optimization.symmetry``); the result says
  whether they fit the friction polygon and the motor limits. ``required_friction`` is still
  the least friction of any distribution, so the closure's price shows beside it.
* ``min_friction_ratio``: ``min max_i friction_used_i``, the least friction the rover can stand
  on (the quantity seed 001's least-risk planner ranks paths by). Quasi-convex (each sublevel
  set is a polyhedron), solved exactly by the Dinkelbach-type algorithm for generalised
  fractional programmes (Crouzeix, Ferland & Schaible 1985, "An algorithm for generalized
  fractional programs", JOTA 47): given s_k, the LP

      P(s_k):  min z  s.t.  equilibrium, limits,  e_k . (T_i, L_i) - s_k N_i <= z w_i

  with weights w_i = N_i of the previous iterate, then s_{k+1} = the largest friction used at
  its solution. Every s_k is achieved by a feasible distribution (an upper bound), s_k never
  increases, and z = 0 at s_k proves optimality (no distribution uses less friction on every
  wheel); it stops there, or when s stops improving by more than ``ratio_tolerance``.
  Convergence is superlinear: 1-3 LPs from the previous cycle's s and N.

Degenerate optima, exact regularisation: both LPs have large optimal faces (any split of the
traction between the wheels of one side costs the same sum |T|; only the worst wheel is pinned
in min-max). The LPs carry ``regularisation / 2 * sum (T_i^2 + L_i^2)`` (forces in units of
W; ``lp_regularisation`` in min_traction_sum): for a small enough weight the regularised LP's
solution is an exact LP optimum, the one of least norm (Mangasarian & Meyer 1979, "Nonlinear
perturbation of linear programs"), so the optimum value is unchanged while the published
distribution is unique and smooth (no wheel is left idle for nothing) and ADMM converges far
faster. How small is small enough depends on the LP: the tests and ``rover_bench torque``
check the optimum against scipy's HiGHS on the unregularised LP.

Every cycle computes the required friction s* (the P(s) sequence) first, whatever the
objective: it is reported, and it decides feasibility without relying on OSQP's infeasibility
detection. Then:

* s* <= mu (the friction estimate): the objective's programme with mu (for
  min_friction_ratio, the last P(s) solution). Status ``optimal``.
* s* > mu: no distribution holds with mu. Best effort: the objective's programme with the
  friction relaxed uniformly to s* (the least infinity-norm friction slack: that is the relaxed
  problem), status ``friction_limited``, broken constraint ``friction``.
* P(s) infeasible (the motor limits cannot hold the rover whatever the friction) or the solver
  fails: the relaxed LP, always feasible, with penalised slacks on the equilibrium rows and on
  the motor limits, friction at mu kept; status ``relaxed``, broken = the slacks in use
  (``torque_limit:<wheel>`` or ``equilibrium``: the assumed contacts cannot hold the rover,
  e.g. it tips over). The published torques are clipped to the
  limits; the forces are those of the relaxed solution.

OSQP: one solver per programme, set up once with a fixed sparsity (structural zeros kept
explicit), then ``update(Ax=, l=, u=)`` each cycle and warm-started from the last solution;
the status of every solve is checked (``solved`` or ``solved inaccurate``, else the fallback
path). When polishing fails (the ADMM iterate is only eps-accurate) the final programme is
continued once with ten times tighter tolerances. Every published number is finite.

Example::

    >>> qs = QuasiStaticModel(load_rover('rocker_bogie_6w'))
    >>> opt = TorqueOptimizer(qs, OptimizerSettings(objective='min_friction_ratio'))
    >>> b = math.radians(20.0)                  # a 20 degree slope, body pitched with it
    >>> eq = qs.equilibrium({}, np.full(6, b), up=(math.sin(b), 0.0, math.cos(b)))
    >>> round(opt.solve(eq).required_friction, 4)                        # tan(20 deg)
    0.364
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
import time
from typing import Optional, Sequence

import numpy as np
import osqp
from osqp import ext_builtin as _ext
import scipy.sparse as sp

from rover_control.contact import contact_law, ContactLaw, friction_gauge
from rover_control.model.settings import check, setting
from rover_control.optimization.quasi_static import (Equilibrium, load_per_unit_mass,
                                                     QuasiStaticModel, up_from_quaternion)
from rover_control.optimization.symmetry import ClosureError, symmetry_closure
from rover_control.vehicles import layout_of

OBJECTIVES = ('min_traction_sum', 'min_friction_ratio', 'min_power')
# Closures of the static indeterminacy by assumption instead of by optimisation: valid only
# for vehicles whose layout has them (``symmetry``: two axles, ``vehicles.articulated``).
CLOSURES = ('symmetry',)
_OK = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_INFEASIBLE = (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
               osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE)
_INF = 1e30            # OSQP's infinity is 1e30
_N_FLOOR = 1e-3        # forces below 0.1% of W are noise at the solver's tolerance
# Smallest Dinkelbach weight w_i (units of W; a wheel's fair share is 1/n). The weights come
# from the previous iterate, or from the previous cycle at a cycle's first LP: a wheel that
# carried almost nothing there but must carry load now would get almost no slack, so the LP
# piles its tangential force on it and the next s is absurd (tens), and P(s) at such an s is
# so badly scaled that ADMM stalls. Any positive weights have the same fixed point s*.
_W_FLOOR = 0.05
_S_START_MAX = 2.0     # a cycle's first P(s) never starts above this friction
_MARGIN = 1e-4         # relative friction margin above s* for the follow-up programme
_W_RESIDUAL = 20.0     # relaxed LP: cost of an equilibrium residual (per unit of W)
_W_TORQUE = 5.0        # relaxed LP: cost of exceeding a motor limit (per unit of W)


class OptimizerError(ValueError):
    """Bad optimiser settings or inputs; the message says which and why."""


# --------------------------------------------------------------------------------------------
# Settings and results
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class OptimizerSettings:
    """Optimiser settings: each field is the torque_optimizer node's live parameter of that
    name (``rover_control.model.settings``). In the paper's symbols: friction is mu,
    lateral_friction_ratio lambda = mu_lateral / mu (the ellipse's axis ratio; 1 = isotropic
    Coulomb, as in the plant), friction_facets K, torque_min / torque_max Gamma_min / Gamma_max
    (every wheel; the node narrows their range to its vehicle's motor limit). ratio_tolerance
    stops the friction-ratio iteration when the LP value z > -this (friction units);
    lateral_weight enters the 1-norm of min_traction_sum and the 2-norm of min_power; the
    regularisers weigh T and L in units of the weight W (the min_traction_sum LP's optimum is
    more sensitive to it, hence its smaller default).
    """

    objective: str = setting('min_friction_ratio', 'what the torque distribution minimises, or '
                             'symmetry: seed 001 closure (two-axle vehicles)',
                             choices=OBJECTIVES + CLOSURES)
    friction: float = setting(0.8, 'wheel-ground friction coefficient estimate mu', '', 0.001, 5.0)
    lateral_friction_ratio: float = setting(1.0, 'lateral / longitudinal friction (axis ratio of '
                                            'the friction ellipse)', '', 0.001, 10.0)
    friction_facets: int = setting(8, 'sides of the friction polygon inscribed in the ellipse (a '
                                   'multiple of 4)', '', 4, 64)
    torque_min: float = setting(-3.0, 'lowest wheel torque allowed (within the motor limit)',
                                'N m', -100.0, 100.0)
    torque_max: float = setting(3.0, 'highest wheel torque allowed (within the motor limit)',
                                'N m', -100.0, 100.0)
    eps_abs: float = setting(0.0001, 'OSQP absolute tolerance (on forces / weight)', '', 1e-10,
                             0.01)
    eps_rel: float = setting(0.0001, 'OSQP relative tolerance', '', 1e-10, 0.01)
    max_iter: int = setting(4000, 'OSQP iterations per solve', '', 10, 1000000)
    ratio_tolerance: float = setting(0.0001, 'stop the friction-ratio iteration at this '
                                     'precision', '', 1e-10, 0.01)
    max_ratio_iterations: int = setting(20, 'LPs per friction-ratio solve', '', 1, 200)
    lateral_weight: float = setting(1.0, 'cost of lateral force relative to traction', '', 0.0,
                                    10.0)
    regularisation: float = setting(0.3, 'exact-regulariser weight on the tangential forces in '
                                    'the friction-ratio LPs (forces / weight)', '', 0.0, 10.0)
    lp_regularisation: float = setting(0.1, 'the same in the min_traction_sum LP', '', 0.0, 10.0)

    def validated(self, torque_limit: float = math.inf) -> 'OptimizerSettings':
        """Return self or raise OptimizerError naming the first bad field."""
        check(self, OptimizerError)
        if self.friction_facets % 4:
            raise OptimizerError(f'friction_facets={self.friction_facets!r} must be a multiple '
                                 'of 4 in [4, 64]')
        lo, hi = self.torque_min, self.torque_max
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise OptimizerError(f'torque_min {lo} must be below torque_max {hi}')
        if lo < -torque_limit - 1e-9 or hi > torque_limit + 1e-9:
            raise OptimizerError(f'torque limits [{lo}, {hi}] exceed the motor limit '
                                 f'+-{torque_limit} N m')
        return self


@dataclass(frozen=True)
class TorqueSolution:
    """One optimisation, per-wheel arrays in wheel order.

    torques: Gamma_i = r T_i, N m (within the torque limits).  normal, traction, lateral:
    predicted contact forces, N.  friction_used: the polygon gauge per wheel.
    required_friction: s*, the least friction any distribution needs (inf if none holds).
    friction_of_solution: the largest friction_used of this distribution.
    status: 'optimal' | 'friction_limited' | 'relaxed' | 'failed'.  broken: what could not
    be met ('' | 'friction' | 'torque_limit:<wheel>' | 'equilibrium').  active: active
    constraints at the solution.  solver_status: the last OSQP status text.  iterations,
    solves: OSQP iterations and solves of this optimisation.  solve_time: s inside OSQP
    (solve_time + polish).  wall_time: s for the whole optimisation.  residual: largest
    equilibrium residual of the published forces, N or N m.  solve_times, solve_walls: per
    OSQP solve, s inside OSQP and s of the whole solve call.
    """

    torques: np.ndarray
    normal: np.ndarray
    traction: np.ndarray
    lateral: np.ndarray
    friction_used: np.ndarray
    required_friction: float
    friction_of_solution: float
    objective: str
    objective_value: float
    status: str
    broken: str = ''
    active: str = ''
    solver_status: str = ''
    iterations: int = 0
    solves: int = 0
    solve_time: float = 0.0
    wall_time: float = 0.0
    residual: float = 0.0
    ratio_iterations: int = 0
    solve_times: tuple = field(default_factory=tuple)
    solve_walls: tuple = field(default_factory=tuple)


# --------------------------------------------------------------------------------------------
# One OSQP programme with fixed sparsity
# --------------------------------------------------------------------------------------------

class _Program:
    """An OSQP problem ``min 1/2 x'Px + q'x, l <= Ax <= u`` whose A keeps a fixed pattern.

    ``mask`` (rows, vars) marks every entry that may ever be non-zero; values live in ``data``
    (CSC order) and ``pos[r, c]`` gives an entry's index in it.

    The solver is OSQP's compiled ``OSQPSolver`` itself (``osqp.ext_builtin``, what
    ``osqp.OSQP`` wraps): set up once here, then ``update_data_mat`` / ``update_data_vec`` and
    ``solve``. The Python wrapper's per-call work (re-clipping bounds, a derivative cache, a
    namespace of the whole info struct on every solve) cost ~40 us a solve, a quarter of an
    ADMM solve of these programmes; everything it would check is fixed by construction here
    (CSC with sorted indices, P diagonal hence upper triangular, bounds clipped to +-1e30).
    """

    def __init__(self, name: str, mask: np.ndarray, values: np.ndarray, p_diag: np.ndarray,
                 q: np.ndarray, lower: np.ndarray, upper: np.ndarray, settings: dict):
        self.name = name
        self.mask = mask
        rows, cols = mask.shape
        c_idx, r_idx = np.nonzero(mask.T)                          # column-major order
        self.pos = np.full(mask.shape, -1, dtype=np.int64)
        self.pos[r_idx, c_idx] = np.arange(r_idx.size)
        self.data = values[r_idx, c_idx].astype(float)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(c_idx, minlength=cols))])
        a = sp.csc_matrix((self.data.copy(), r_idx.astype(np.int32), indptr.astype(np.int32)),
                          shape=(rows, cols))
        nz = np.flatnonzero(p_diag)
        p = sp.csc_matrix((p_diag[nz], (nz, nz)), shape=(cols, cols))
        self.q = q.astype(float)
        self.lower = np.maximum(lower.astype(float), -_INF)
        self.upper = np.minimum(upper.astype(float), _INF)
        self.settings = _ext.OSQPSettings()
        _ext.osqp_set_default_settings(self.settings)
        for key, value in settings.items():
            setattr(self.settings, key, value)
        self.solver = _ext.OSQPSolver(_ext.CSC(p), self.q, _ext.CSC(a), self.lower, self.upper,
                                      rows, cols, self.settings)
        self.n_var = cols

    def positions(self, rows, cols) -> np.ndarray:
        """Indices in ``data`` of the entries (rows[k], cols[k]); they must be in the mask."""
        p = self.pos[np.asarray(rows), np.asarray(cols)]
        if np.any(p < 0):
            raise AssertionError(f'{self.name}: entry outside the sparsity pattern')
        return p

    def reset(self):
        """Forget the warm start and the adapted step size (after a failed solve: its iterate
        and rho would only slow the next problem down)."""
        self.solver.warm_start(np.zeros(self.n_var), np.zeros(self.lower.size))
        self.solver.update_rho(self.settings.rho)

    def update_settings(self, **changes):
        """Change OSQP settings (tolerances, max_iter) without a new setup."""
        for key, value in changes.items():
            setattr(self.settings, key, value)
        self.solver.update_settings(self.settings)

    def push(self, matrix: bool = True, bounds: bool = True):
        """Hand the changed data to OSQP (same sparsity: no new setup; a new A refactors the
        KKT matrix)."""
        if matrix:
            self.solver.update_data_mat(None, None, self.data, None)
        if bounds:
            self.solver.update_data_vec(None, self.lower, self.upper)

    def solve(self, log=None):
        """(status_val, status text, x or None, iterations, time s, polished); the call is
        added to ``log`` when given."""
        t0 = time.perf_counter()
        self.solver.solve()
        wall = time.perf_counter() - t0
        info = self.solver.info
        status = info.status_val
        spent = info.solve_time + info.polish_time
        x = self.solver.solution.x if status in _OK else None      # a fresh array
        if x is not None and (x.shape != (self.n_var,) or not np.isfinite(x).all()):
            x = None
        text, iterations = info.status, info.iter
        if log is not None:
            log.add(text, iterations, spent, wall)
        return status, text, x, iterations, spent, info.status_polish == 1

    def solve_refined(self, eps_abs: float, eps_rel: float, log):
        """Solve; if polishing failed (the ADMM iterate is only eps-accurate), continue from it
        once with tolerances ten times tighter. Returns (status_val, x)."""
        status, text, x, it, spent, polished = self.solve(log)
        if status in _OK and not polished:
            self.update_settings(eps_abs=eps_abs * 0.1, eps_rel=eps_rel * 0.1)
            status2, text, x2, it, spent, _ = self.solve(log)
            self.update_settings(eps_abs=eps_abs, eps_rel=eps_rel)
            if status2 in _OK and x2 is not None:
                status, x = status2, x2
        return status, x


# --------------------------------------------------------------------------------------------
# The optimiser
# --------------------------------------------------------------------------------------------

class TorqueOptimizer:
    """Wheel torques and contact forces from ``Equilibrium`` rows, by OSQP (see module doc).

    Args:
        model: the QuasiStaticModel whose equilibria will be solved (fixes the sparsity).
        settings: OptimizerSettings.
        law: the ground law whose friction rows bound each wheel's force
            (``rover_control.contact``; default Coulomb). A law with a ``friction_limit()``
            (a soil) sets mu and lambda: its values replace the settings' ``friction`` and
            ``lateral_friction_ratio`` in ``self.settings``.
    """

    def __init__(self, model: QuasiStaticModel, settings: OptimizerSettings = OptimizerSettings(),
                 law: Optional[ContactLaw] = None):
        self.model = model
        self.law = contact_law('coulomb') if law is None else law
        self.n = model.n_wheels
        self.radius = model.radius
        self.torque_limit = float(model.model.wheel_torque_limit)
        self.wheel_names = model.wheel_names
        self.rows = model.rows
        self.m = len(self.rows)
        self._eq_pattern = np.asarray(model._pattern, dtype=bool)
        self._length = max(float(np.max(np.abs(model.model.wheel_centres()))), 0.1)
        self._off_pattern = np.flatnonzero(~self._eq_pattern.ravel())
        self._row_scale = np.ones(self.m)
        self._row_scale[3:] = 1.0 / self._length
        layout = layout_of(model.model)
        self._axles = layout.axles() if hasattr(layout, 'axles') else None
        self.settings = self._on_ground(self._checked(settings))
        self._build()
        self._s_prev: Optional[float] = None
        self._n_prev: Optional[np.ndarray] = None

    # -- settings -----------------------------------------------------------------------------
    def update_settings(self, settings: OptimizerSettings):
        """Apply new settings: tolerances at once, the friction polygon by rebuilding."""
        settings = self._on_ground(self._checked(settings))
        old = self.settings
        self.settings = settings
        if (settings.friction_facets, settings.lateral_friction_ratio,
                settings.lateral_weight, settings.regularisation,
                settings.lp_regularisation) != (
                    old.friction_facets, old.lateral_friction_ratio, old.lateral_weight,
                    old.regularisation, old.lp_regularisation):
            self._build()
            return
        if (settings.eps_abs, settings.eps_rel, settings.max_iter) != (
                old.eps_abs, old.eps_rel, old.max_iter):
            for prog in self._programs():
                prog.update_settings(eps_abs=settings.eps_abs, eps_rel=settings.eps_rel,
                                     max_iter=settings.max_iter)

    def _checked(self, settings: OptimizerSettings) -> OptimizerSettings:
        settings = settings.validated(self.torque_limit)
        if settings.objective == 'symmetry' and self._axles is None:
            raise OptimizerError(f'objective symmetry needs a two-axle vehicle (layout '
                                 f'articulated); {self.model.model.name} is '
                                 f'{self.model.model.layout}')
        return settings

    def _on_ground(self, settings: OptimizerSettings) -> OptimizerSettings:
        limit = self.law.friction_limit()
        if limit is None:
            return settings
        mu, ratio = limit
        return replace(settings, friction=float(min(max(mu, 1e-3), 5.0)),
                       lateral_friction_ratio=float(min(max(ratio, 1e-3), 10.0)))

    def _osqp_settings(self) -> dict:
        s = self.settings
        return dict(verbose=False, eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=s.max_iter,
                    polishing=True, polish_refine_iter=3, warm_starting=True,
                    adaptive_rho=True, adaptive_rho_interval=25, check_termination=5,
                    # The programmes are scaled by construction (forces / W, moments / W L):
                    # OSQP's Ruiz equilibration on top doubles the ADMM iterations here.
                    scaling=0)

    def _programs(self):
        return [p for p in (self._lp, self._qp, self._ratio, self._relaxed, self._eval)
                if p is not None]

    # -- layout ---------------------------------------------------------------------------------
    # Variables: N (n), T (n), L (n), then per programme extras. Rows: equilibrium (m),
    # normal (n), friction (K n: wheel i, facet k at K i + k), torque (n), then extras.
    def _base_blocks(self, extra_vars: int):
        n, m, k = self.n, self.m, self.settings.friction_facets
        n_var = 3 * n + extra_vars
        poly = self._polygon
        rows = m + n + k * n + n
        mask = np.zeros((rows, n_var), dtype=bool)
        vals = np.zeros((rows, n_var))
        mask[:m, :3 * n] = self._eq_pattern
        r_n = m + np.arange(n)
        mask[r_n, np.arange(n)] = True
        vals[r_n, np.arange(n)] = 1.0
        r_f = m + n + np.arange(k * n)
        wheel = np.repeat(np.arange(n), k)
        facet = np.tile(np.arange(k), n)
        for col, coef in ((wheel, -self.settings.friction * np.ones(k * n)),
                          (n + wheel, poly[facet, 0]), (2 * n + wheel, poly[facet, 1])):
            mask[r_f, col] = True
            vals[r_f, col] = coef
        r_t = m + n + k * n + np.arange(n)
        mask[r_t, n + np.arange(n)] = True
        vals[r_t, n + np.arange(n)] = 1.0
        lower = np.concatenate([np.zeros(m), np.zeros(n), -_INF * np.ones(k * n),
                                self._torque_bounds()[0]])
        upper = np.concatenate([np.zeros(m), _INF * np.ones(n), np.zeros(k * n),
                                self._torque_bounds()[1]])
        layout = dict(r_n=r_n, r_f=r_f, r_t=r_t, wheel=wheel, facet=facet)
        return mask, vals, lower, upper, layout

    def _torque_bounds(self, weight: float = 1.0):
        s = self.settings
        scale = self.radius * max(weight, 1e-9)
        return (np.full(self.n, s.torque_min / scale), np.full(self.n, s.torque_max / scale))

    def _build(self):
        s = self.settings
        self._polygon = self.law.friction_rows(s.friction_facets, s.lateral_friction_ratio)
        n = self.n
        opts = self._osqp_settings()
        lw = s.lateral_weight

        # min_traction_sum: extras u (n) >= |T|, v (n) >= |L|.
        mask, vals, lo, hi, lay = self._base_blocks(2 * n)
        extra = np.zeros((4 * n, 5 * n), dtype=bool)
        ev = np.zeros((4 * n, 5 * n))
        for blk, (var, sign) in enumerate(((n, -1.0), (n, 1.0), (2 * n, -1.0), (2 * n, 1.0))):
            r = blk * n + np.arange(n)
            aux = (3 * n if var == n else 4 * n) + np.arange(n)
            extra[r, var + np.arange(n)] = True
            ev[r, var + np.arange(n)] = sign
            extra[r, aux] = True
            ev[r, aux] = 1.0
        q = np.concatenate([np.zeros(3 * n), np.ones(n), lw * np.ones(n)])
        reg = np.concatenate([np.zeros(n), s.lp_regularisation * np.ones(2 * n)])
        self._lp = _Program('min_traction_sum', np.vstack([mask, extra]), np.vstack([vals, ev]),
                            np.concatenate([reg, np.zeros(2 * n)]), q,
                            np.concatenate([lo, np.zeros(4 * n)]),
                            np.concatenate([hi, _INF * np.ones(4 * n)]), opts)
        self._lp_layout = lay

        # min_power: P on T (and the lateral tie-break on L).
        mask, vals, lo, hi, lay = self._base_blocks(0)
        p_diag = np.concatenate([np.zeros(n), np.ones(n), lw * np.ones(n)])
        self._qp = _Program('min_power', mask, vals, p_diag, np.zeros(3 * n), lo, hi, opts)
        self._qp_layout = lay

        self._ratio, self._ratio_layout = self._ratio_program(pattern=False)
        self._eval = None          # built on first evaluate()
        self._relaxed, self._relaxed_layout = self._relaxed_program()

    def _ratio_program(self, pattern: bool):
        """P(s): min z with friction rows e.(T, L) - s N - w z <= 0; optional pattern rows
        T_i - d_i alpha = 0 (a torque pattern scaled by a free alpha)."""
        n = self.n
        extra_vars = 2 if pattern else 1
        mask, vals, lo, hi, lay = self._base_blocks(extra_vars)
        z = 3 * n
        mask[lay['r_f'], z] = True
        vals[lay['r_f'], z] = -1.0
        if pattern:
            pm = np.zeros((n, 3 * n + 2), dtype=bool)
            pv = np.zeros((n, 3 * n + 2))
            pm[np.arange(n), n + np.arange(n)] = True
            pv[np.arange(n), n + np.arange(n)] = 1.0
            pm[:, 3 * n + 1] = True
            pv[:, 3 * n + 1] = -1.0
            mask, vals = np.vstack([mask, pm]), np.vstack([vals, pv])
            lo, hi = np.concatenate([lo, np.zeros(n)]), np.concatenate([hi, np.zeros(n)])
            lay['r_p'] = len(lo) - n + np.arange(n)
        q = np.zeros(3 * n + extra_vars)
        q[z] = 1.0
        p_diag = np.zeros(3 * n + extra_vars)
        p_diag[n:3 * n] = self.settings.regularisation
        if pattern:                        # alpha, the pattern's scale, is a traction too
            p_diag[3 * n + 1] = self.settings.regularisation
        opts = self._osqp_settings()
        if pattern:                        # an analysis tool: robustness before speed
            opts['max_iter'] = 10 * opts['max_iter']
        prog = _Program('min_friction_ratio' + ('_pattern' if pattern else ''), mask, vals,
                        p_diag, q, lo, hi, opts)
        lay['z'] = z
        return prog, lay

    def _relaxed_program(self):
        """Always feasible: equilibrium residual e+ - e- and torque excess e_t (all >= 0,
        weights _W_RESIDUAL and _W_TORQUE per unit of W) with the friction at the estimate
        kept hard, and the traction sum (u >= |T|) as the last criterion. (Larger weights make
        ADMM oscillate without changing the answer's meaning: it is a best effort.)"""
        n, m = self.n, self.m
        mask, vals, lo, hi, lay = self._base_blocks(2 * m + 2 * n)
        ep, em, et, u = 3 * n, 3 * n + m, 3 * n + 2 * m, 3 * n + 2 * m + n
        n_var = 3 * n + 2 * m + 2 * n
        rows_m = np.arange(m)
        mask[rows_m, ep + rows_m] = True
        vals[rows_m, ep + rows_m] = 1.0
        mask[rows_m, em + rows_m] = True
        vals[rows_m, em + rows_m] = -1.0
        # The torque rows become T - e_t <= hi; a second block T + e_t >= lo follows.
        wheels = np.arange(n)
        mask[lay['r_t'], et + wheels] = True
        vals[lay['r_t'], et + wheels] = -1.0
        t_lo = lo[lay['r_t']].copy()
        lo[lay['r_t']] = -_INF
        n_slack = 2 * m + n
        extra_rows = n + n_slack + 2 * n
        bm = np.zeros((extra_rows, n_var), dtype=bool)
        bv = np.zeros((extra_rows, n_var))
        bm[wheels, n + wheels] = True                       # T + e_t >= lo
        bv[wheels, n + wheels] = 1.0
        bm[wheels, et + wheels] = True
        bv[wheels, et + wheels] = 1.0
        r_s = n + np.arange(n_slack)                        # e+, e-, e_t >= 0
        bm[r_s, ep + np.arange(n_slack)] = True
        bv[r_s, ep + np.arange(n_slack)] = 1.0
        for blk, sign in enumerate((-1.0, 1.0)):            # u -+ T >= 0
            r = n + n_slack + blk * n + wheels
            bm[r, n + wheels] = True
            bv[r, n + wheels] = sign
            bm[r, u + wheels] = True
            bv[r, u + wheels] = 1.0
        q = np.concatenate([np.zeros(3 * n), _W_RESIDUAL * np.ones(2 * m),
                            _W_TORQUE * np.ones(n), np.ones(n)])
        p_diag = np.zeros(n_var)
        p_diag[n:3 * n] = self.settings.regularisation
        prog = _Program('relaxed', np.vstack([mask, bm]), np.vstack([vals, bv]), p_diag, q,
                        np.concatenate([lo, t_lo, np.zeros(n_slack + 2 * n)]),
                        np.concatenate([hi, _INF * np.ones(extra_rows)]),
                        self._osqp_settings())
        base_rows = len(lo)
        lay.update(ep=ep, em=em, et=et, r_tlo=base_rows + wheels)
        return prog, lay

    # -- per-cycle data -----------------------------------------------------------------------
    def _scaled(self, eq: Equilibrium):
        """(A, b) with x in units of W, force rows in W, moment and joint rows in W * length."""
        if eq.matrix.shape != (self.m, 3 * self.n):
            raise OptimizerError(f'equilibrium has shape {eq.matrix.shape}, expected '
                                 f'{(self.m, 3 * self.n)}')
        if not (np.isfinite(eq.matrix).all() and np.isfinite(eq.rhs).all()):
            raise OptimizerError('equilibrium rows are not finite')
        if self._off_pattern.size and eq.matrix.ravel()[self._off_pattern].any():
            raise OptimizerError('equilibrium has entries outside the fixed sparsity pattern')
        wx, wy, wz = eq.load.tolist()
        weight = eq.total_mass * math.sqrt(wx * wx + wy * wy + wz * wz)    # eq.weight
        if not weight > 1e-9:
            raise OptimizerError('the load is zero: nothing to balance')
        return eq.matrix * self._row_scale[:, None], eq.rhs * (self._row_scale / weight), weight

    def _load(self, prog: _Program, lay: dict, a: np.ndarray, b: np.ndarray, weight: float,
              in_contact: np.ndarray, friction: float, torques=None):
        """Write this cycle's equilibrium, contacts, friction and torque limits into ``prog``."""
        m = self.m
        eqpos = getattr(prog, '_eqpos', None)
        if eqpos is None:
            rr, cc = np.nonzero(self._eq_pattern)
            prog._eqpos = prog.positions(rr, cc)
            prog._fricpos = prog.positions(lay['r_f'], lay['wheel'])
            eqpos = prog._eqpos
        prog.data[eqpos] = a[self._eq_pattern]
        prog.data[prog._fricpos] = -friction
        prog.lower[:m] = b
        prog.upper[:m] = b
        prog.upper[lay['r_n']] = np.where(in_contact, _INF, 0.0)
        t_lo, t_hi = self._torque_bounds(weight)
        if torques is not None:
            t_lo = t_hi = np.asarray(torques, dtype=float) / (self.radius * weight)
        if 'r_tlo' in lay:                     # relaxed: T - e_t <= hi, T + e_t >= lo
            prog.upper[lay['r_t']] = t_hi
            prog.lower[lay['r_tlo']] = t_lo
        else:
            prog.lower[lay['r_t']] = t_lo
            prog.upper[lay['r_t']] = t_hi

    # -- the public calls ---------------------------------------------------------------------
    def solve(self, eq: Equilibrium, in_contact: Optional[Sequence[bool]] = None,
              settings: Optional[OptimizerSettings] = None) -> TorqueSolution:
        """Optimal torques and contact forces for one equilibrium (see the module docstring).

        Args:
            eq: from QuasiStaticModel.equilibrium.
            in_contact: (n,) bools, wheels known to touch the ground (default all).
            settings: optional new settings (applied as by update_settings).
        """
        t0 = time.perf_counter()
        if settings is not None:
            self.update_settings(settings)
        s = self.settings
        contact = self._contact(in_contact)
        a, b, weight = self._scaled(eq)
        log = _Log()
        ratio = self._required_friction(a, b, weight, contact, log)
        if ratio is None:
            x, broken = self._solve_relaxed(a, b, weight, contact, s.friction, log)
            return self._result(eq, x, weight, log, t0, status='relaxed', broken=broken,
                                required=None, contact=contact)
        s_star, x_ratio = ratio
        limited = s_star > s.friction
        status = 'friction_limited' if limited else 'optimal'
        broken = 'friction' if limited else ''
        if s.objective == 'symmetry':
            return self._solve_symmetry(eq, x_ratio[:3 * self.n], weight, log, t0, s_star,
                                        contact)
        if s.objective == 'min_friction_ratio':
            # P(s*)'s regulariser already picked the least-norm distribution using s*.
            return self._result(eq, x_ratio[:3 * self.n], weight, log, t0, status=status,
                                broken=broken, required=s_star, contact=contact)
        mu = s_star * (1.0 + _MARGIN) + 1e-6 if limited else s.friction
        x = self._solve_objective(s.objective, a, b, weight, contact, mu, log)
        if x is None and not limited:          # numerically on the edge: relax to s*
            mu = max(mu, s_star * (1.0 + _MARGIN) + 1e-6)
            x = self._solve_objective(s.objective, a, b, weight, contact, mu, log)
        if x is None:                          # the ratio iterate is a valid distribution
            x = x_ratio[:3 * self.n]
        return self._result(eq, x, weight, log, t0, status=status, broken=broken,
                            required=s_star, contact=contact)

    def _solve_symmetry(self, eq, x_ratio, weight, log, t0, s_star, contact):
        """Seed 001's symmetry closure (``optimization.symmetry``): the forces are determined,
        not chosen. 'optimal' when they fit the friction polygon and the torque limits, else
        'friction_limited' with what they break; with a wheel off the ground or a negative
        normal force the closure does not hold, and the least-friction distribution is
        published instead (broken 'closure')."""
        s = self.settings
        try:
            if not contact.all():
                raise ClosureError('a wheel is off the ground')
            c = symmetry_closure(eq, self._axles.front, self._axles.rear)
            if np.min(c.normal) < -_N_FLOOR * weight:
                raise ClosureError('a normal force would be negative')
        except ClosureError:
            return self._result(eq, x_ratio, weight, log, t0, status='friction_limited',
                                broken='closure', required=s_star, contact=contact)
        x = np.concatenate([c.normal, c.traction, c.lateral]) / weight
        used = friction_gauge(self._polygon, c.normal, c.traction, c.lateral, _N_FLOOR * weight)
        tau = self.radius * c.traction
        over = [self.wheel_names[i] for i in range(self.n)
                if not s.torque_min - 1e-9 <= tau[i] <= s.torque_max + 1e-9]
        broken = ('friction' if float(used.max()) > s.friction * (1.0 + 1e-9) else
                  f'torque_limit:{over[0]}' if over else '')
        return self._result(eq, x, weight, log, t0,
                            status='friction_limited' if broken else 'optimal', broken=broken,
                            required=s_star, contact=contact)

    def evaluate(self, eq: Equilibrium, torques: Optional[Sequence[float]] = None,
                 pattern: Optional[Sequence[float]] = None,
                 in_contact: Optional[Sequence[bool]] = None) -> TorqueSolution:
        """The least friction a GIVEN torque set needs on this equilibrium.

        Either ``torques`` (N m, fixed) or ``pattern`` (torques proportional to it, the scale
        free: ``pattern=np.ones(n)`` is "equal torques"). N and L are chosen to need the least
        friction (same Dinkelbach iteration). If no equilibrium exists with these torques the
        result has status 'infeasible', required_friction inf and the forces of the relaxed LP
        (which does not keep the given torques).
        """
        t0 = time.perf_counter()
        if (torques is None) == (pattern is None):
            raise OptimizerError('give exactly one of torques or pattern')
        contact = self._contact(in_contact)
        a, b, weight = self._scaled(eq)
        log = _Log()
        if torques is not None:
            tau = np.asarray(torques, dtype=float).reshape(-1)
            if tau.shape != (self.n,) or not np.all(np.isfinite(tau)):
                raise OptimizerError(f'need {self.n} finite torques, got {torques!r}')
            ratio = self._required_friction(a, b, weight, contact, log, torques=tau,
                                            warm=False)
        else:
            d = np.asarray(pattern, dtype=float).reshape(-1)
            if d.shape != (self.n,) or not np.all(np.isfinite(d)) or not np.any(d):
                raise OptimizerError(f'need {self.n} finite pattern values, not all zero')
            if self._eval is None:
                self._eval, self._eval_layout = self._ratio_program(pattern=True)
            prog, lay = self._eval, self._eval_layout
            rr = lay['r_p']
            prog.data[prog.positions(rr, np.full(self.n, 3 * self.n + 1))] = -d
            ratio = self._required_friction(a, b, weight, contact, log, prog=(prog, lay),
                                            warm=False)
        if ratio is None:
            x, broken = self._solve_relaxed(a, b, weight, contact, self.settings.friction, log,
                                            torques=tau if torques is not None else None)
            return self._result(eq, x, weight, log, t0, status='infeasible', broken=broken,
                                required=math.inf, objective='evaluate', contact=contact)
        s_star, x = ratio
        return self._result(eq, x[:3 * self.n], weight, log, t0, status='optimal', broken='',
                            required=s_star, objective='evaluate', contact=contact)

    # -- stages -------------------------------------------------------------------------------
    def _contact(self, in_contact) -> np.ndarray:
        if in_contact is None:
            return np.ones(self.n, dtype=bool)
        c = np.asarray(in_contact, dtype=bool).reshape(-1)
        if c.shape != (self.n,):
            raise OptimizerError(f'in_contact needs {self.n} flags')
        if not c.any():
            raise OptimizerError('no wheel in contact: nothing can carry the rover')
        return c

    def _required_friction(self, a, b, weight, contact, log, torques=None, prog=None,
                           warm=True):
        """s* and the distribution achieving it, by the Dinkelbach-type iteration on P(s);
        None if P(s) is infeasible (no distribution within the limits at any friction).

        The iteration keeps a bracket: ``best`` is the least-friction distribution found (its
        friction s_best >= s* is achieved), and every P(s_k) with z > 0 proves s* > s_k (a
        distribution needing s* <= s_k would give z <= 0). From above (z < 0) the next s is
        s_best, the classic step. From below (a cycle's first LP starts at the last cycle's
        s*, which may now be too little) the solution's largest ratio can be absurd (a
        wheel barely loaded but pushed), so the next s is ``s_k + 1.5 z`` (z is in friction
        units: the weights are the normal forces of the last iterate), capped by s_best.
        It stops when P(s_k) has value 0 within ratio_tolerance, when the bracket closes, or
        when s stops improving.
        """
        s = self.settings
        tol = s.ratio_tolerance
        prog, lay = prog if prog is not None else (self._ratio, self._ratio_layout)
        n = self.n
        self._load(prog, lay, a, b, weight, contact, 1.0, torques=torques)
        zpos = getattr(prog, '_zpos', None)
        if zpos is None:
            prog._zpos = prog.positions(lay['r_f'], np.full(lay['r_f'].size, lay['z']))
            zpos = prog._zpos
        if warm and self._s_prev is not None and self._n_prev is not None:
            s_k, n_prev = min(self._s_prev, _S_START_MAX), self._n_prev
        else:
            s_k, n_prev = 1.0, np.full(n, 1.0 / max(int(contact.sum()), 1))
        best = None
        lower = 0.0                 # s* > lower
        converged = False
        refined = False
        for k in range(s.max_ratio_iterations):
            # a wheel off the ground gets no slack: its tangential force must be zero
            w = np.where(contact, np.maximum(n_prev, _W_FLOOR), 0.0)[lay['wheel']]
            prog.data[prog._fricpos] = -s_k
            prog.data[zpos] = -w
            prog.push(bounds=k == 0)            # later iterations change only s and w
            status, text, x, it, spent, polished = prog.solve(log)
            if status in _INFEASIBLE:
                return None
            if status not in _OK or x is None:
                prog.reset()                    # do not warm-start the next cycle from this
                break
            s_new, z = self._ratio_of(x, contact, lay)
            stop = self._ratio_stop(s_k, s_new, z, lower, best)
            if stop and not polished and not refined:
                # About to stop on an eps-accurate iterate: s* and the stopping test are only
                # as good as z. Continue this LP once with ten times tighter tolerances.
                refined = True
                prog.update_settings(eps_abs=0.1 * s.eps_abs, eps_rel=0.1 * s.eps_rel)
                status, text, x2, it, spent, _ = prog.solve(log)
                prog.update_settings(eps_abs=s.eps_abs, eps_rel=s.eps_rel)
                if status in _OK and x2 is not None:
                    x = x2
                    s_new, z = self._ratio_of(x, contact, lay)
                    stop = self._ratio_stop(s_k, s_new, z, lower, best)
            if best is None or s_new < best[0]:
                best = (s_new, x)
            log.ratio_iterations = k + 1
            if z > tol:
                lower = max(lower, s_k)
            if stop:
                converged = True
                break
            s_best = best[0]
            s_k = s_best if z < 0.0 else min(s_best, s_k + 1.5 * z)
            n_prev = np.maximum(x[:n], 0.0)
        if best is None:
            return None
        if warm:                  # the next cycle starts here, unless this did not converge
            self._s_prev = best[0] if converged else None
            self._n_prev = np.maximum(best[1][:n], 0.0) if converged else None
        return best

    def _ratio_stop(self, s_k, s_new, z, lower, best) -> bool:
        """P(s_k) has value 0 (s_k = s*), or the bracket (lower, best] has closed, or s stopped
        improving from above."""
        tol = self.settings.ratio_tolerance
        s_best = min(s_new, best[0]) if best is not None else s_new
        if z > tol:
            lower = max(lower, s_k)
        return (abs(z) <= tol or s_best - lower <= tol * max(1.0, s_best)
                or (z < 0.0 and s_k - s_new <= tol * max(1.0, s_new)))

    def _ratio_of(self, x, contact, lay):
        """(largest friction used, z) of a P(s) solution."""
        n = self.n
        used = friction_gauge(self._polygon, np.where(contact, x[:n], 0.0), x[n:2 * n],
                              x[2 * n:3 * n], _N_FLOOR)
        return float(used.max()), float(x[lay['z']])

    def _solve_objective(self, objective, a, b, weight, contact, friction, log):
        prog, lay = ((self._lp, self._lp_layout) if objective == 'min_traction_sum'
                     else (self._qp, self._qp_layout))
        self._load(prog, lay, a, b, weight, contact, friction)
        prog.push()
        status, x = prog.solve_refined(self.settings.eps_abs, self.settings.eps_rel, log)
        if status not in _OK or x is None:
            return None
        return x[:3 * self.n]

    def _solve_relaxed(self, a, b, weight, contact, friction, log, torques=None):
        prog, lay = self._relaxed, self._relaxed_layout
        self._load(prog, lay, a, b, weight, contact, friction, torques=torques)
        prog.push()
        status, x = prog.solve_refined(self.settings.eps_abs, self.settings.eps_rel, log)
        n, m = self.n, self.m
        if status not in _OK or x is None:
            return None, 'solver'
        tol = 1e-5
        broken = []
        eq_res = x[lay['ep']:lay['ep'] + m] + x[lay['em']:lay['em'] + m]
        if np.any(eq_res > tol):
            broken.append('equilibrium')
        et = x[lay['et']:lay['et'] + n]
        broken += [f'torque_limit:{self.wheel_names[i]}' for i in np.flatnonzero(et > tol)]
        return x[:3 * n], ','.join(broken) or 'none'

    # -- results ------------------------------------------------------------------------------
    def _result(self, eq, x, weight, log, t0, status, broken, required, objective=None,
                contact=None):
        n = self.n
        s = self.settings
        objective = objective or s.objective
        if x is None:  # nothing usable: zero torques, normal forces with no traction
            status, broken = 'failed', broken or 'solver'
            nn = np.linalg.lstsq(eq.matrix[:, :n], eq.rhs, rcond=None)[0] / weight
            x = np.concatenate([np.clip(np.nan_to_num(nn), 0.0, None), np.zeros(2 * n)])
        x = np.asarray(x, dtype=float)[:3 * n]
        x = np.where(np.isfinite(x), x, 0.0)
        touching = np.ones(n) if contact is None else np.asarray(contact, dtype=float)
        nn = np.maximum(x[:n], 0.0) * weight * touching      # off the ground: exactly nothing
        tt = x[n:2 * n] * weight * touching
        ll = x[2 * n:3 * n] * weight * touching
        torques = np.clip(self.radius * tt, s.torque_min, s.torque_max)
        if objective == 'evaluate':
            torques = self.radius * tt
        used = friction_gauge(self._polygon, nn, tt, ll, _N_FLOOR * weight)
        of_solution = float(used.max()) if used.size else 0.0
        if required is None:
            required = of_solution
        residual = float(np.max(np.abs(eq.residual(nn, tt, ll)))) if status != 'failed' else 0.0
        if objective == 'min_traction_sum':
            value = float(np.abs(tt).sum())
        elif objective == 'min_power':
            value = float(np.sum(torques ** 2))
        elif objective == 'symmetry':
            value = of_solution
        else:
            value = float(required) if math.isfinite(required) else of_solution
        return TorqueSolution(
            torques=torques, normal=nn, traction=tt, lateral=ll, friction_used=used,
            required_friction=float(required), friction_of_solution=of_solution,
            objective=objective, objective_value=value, status=status, broken=broken,
            active=self._active(nn, tt, used, weight), solver_status=log.last,
            iterations=log.iterations, solves=log.solves, solve_time=log.time,
            wall_time=time.perf_counter() - t0, residual=residual,
            ratio_iterations=log.ratio_iterations, solve_times=tuple(log.times),
            solve_walls=tuple(log.walls))

    def _active(self, normal, traction, used, weight) -> str:
        s = self.settings
        tol = 1e-4
        names = self.wheel_names
        out = []
        tau = self.radius * traction
        for i in range(self.n):
            if normal[i] <= tol * weight:
                out.append(f'lift_off:{names[i]}')
            if used[i] >= s.friction * (1.0 - tol):
                out.append(f'friction:{names[i]}')
            if tau[i] >= s.torque_max - tol or tau[i] <= s.torque_min + tol:
                out.append(f'torque_limit:{names[i]}')
        return ','.join(out)


class _Log:
    """OSQP calls of one optimisation: statuses, iterations, times."""

    def __init__(self):
        self.last = ''
        self.iterations = 0
        self.solves = 0
        self.time = 0.0
        self.times = []
        self.walls = []
        self.ratio_iterations = 0

    def add(self, text: str, iterations: int, spent: float, wall: float):
        self.last = text
        self.iterations += iterations
        self.solves += 1
        self.time += spent
        self.times.append(spent)
        self.walls.append(wall)


class TorqueFeedforward:
    """The quasi-static model and the optimiser in one call, from sensor-level inputs.

    For controllers and benchmarks that want feedforward torques without the node::

        ff = TorqueFeedforward(model, OptimizerSettings(objective='min_friction_ratio'))
        sol = ff(plant.joint_positions(), contact_angles, imu.orientation,
                 imu.linear_acceleration)
        sol.torques, sol.required_friction

    Args:
        model: the rover description (RoverModel).
        settings: OptimizerSettings.
        acceleration_weight: share of the measured acceleration in the load (0..1).
    """

    def __init__(self, model, settings: OptimizerSettings = OptimizerSettings(),
                 acceleration_weight: float = 1.0):
        self.quasi_static = QuasiStaticModel(model)
        self.optimizer = TorqueOptimizer(self.quasi_static, settings)
        self.acceleration_weight = float(acceleration_weight)

    def __call__(self, q, contact_angles=None, orientation=(0.0, 0.0, 0.0, 1.0),
                 specific_force=None, in_contact=None) -> TorqueSolution:
        """q: joint angles by name (rad); contact_angles: (n,) rad, None for the ground
        parallel to the body; orientation: body -> world quaternion (x, y, z, w);
        specific_force: IMU linear acceleration (m/s^2, body) or None for gravity only."""
        up = up_from_quaternion(orientation)
        if contact_angles is None:
            contact_angles = self.quasi_static.body_plane_contact_angles(q, up)
        load = load_per_unit_mass(up, specific_force, self.acceleration_weight)
        eq = self.quasi_static.equilibrium(q, contact_angles, up, load)
        return self.optimizer.solve(eq, in_contact=in_contact)
