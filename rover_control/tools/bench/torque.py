"""Torque optimiser: OSQP solve times against scipy's HiGHS on the same problems, optimum
agreement, and the friction optimised torques need against equal torques, on a rough course.

``rover_bench torque`` drives the plant (no ROS) across the rough-terrain course at about
0.15 m/s with a small wheel-speed loop and samples a few hundred configurations (noisy joint
angles and IMU as the node gets them, the plant's contact angles). On that sequence, in order
and warm-started as the node runs:

* every objective through the OSQP path: the wall time of each OSQP solve call (and OSQP's own
  solve + polish time), and of each complete optimisation, wall and thread CPU time (model rows
  excluded; their build time is reported apart);
* scipy's ``linprog(method='highs')`` on the same programmes: the min_traction_sum LP (without
  the regulariser: the exact LP) one call per configuration, and the least required friction by
  the same Dinkelbach iteration with HiGHS LPs (same stopping rule); their call times and the
  optimum agreement (LP value / W, friction ratio);
* the required friction of equal torques (``evaluate(pattern=ones)``) over that of the
  optimised distribution: mean and worst ratio (configurations where equal torques cannot hold
  the rover at all are counted apart).

Goals (issue 6): median <= 200 us per OSQP solve, <= 2 ms per complete optimisation whatever the
objective, >= 10x faster than HiGHS on the same problems, optima agreeing within 1e-3. Timings
depend on the machine's load: the HiGHS baseline runs side by side in the same process, so the
ratios are the comparable figures; thread CPU times (``time.thread_time``) are reported beside
the wall times because they do not count the time other processes hold the core.
``--facets 4`` measures the coarser friction polygon (the ``friction_facets`` parameter).
"""

from __future__ import annotations

from dataclasses import replace
import math
import time

import numpy as np
from scipy.optimize import linprog

from rover_control.contact import contact_law, friction_gauge
from rover_control.model.description import load_rover
from rover_control.optimization.quasi_static import (load_per_unit_mass, QuasiStaticModel,
                                                     up_from_quaternion)
from rover_control.optimization.torque_optimizer import (OBJECTIVES, OptimizerSettings,
                                                         TorqueOptimizer)
from rover_control.tools.bench.kinematics import WheelSpeedLoop
from rover_sim.plant import PlantConfig, RoverPlant
from rover_sim.terrain import named_course, Terrain

GOAL_SOLVE_US = 200.0
GOAL_COMPLETE_MS = 2.0
GOAL_SPEEDUP = 10.0
GOAL_AGREEMENT = 1e-3


def add_arguments(parser):
    parser.add_argument('--samples', type=int, default=300, help='configurations')
    parser.add_argument('--interval', type=float, default=0.1,
                        help='sim seconds between samples (the node runs every 0.02 s)')
    parser.add_argument('--speed', type=float, default=2.5, help='wheel rate, rad/s')
    parser.add_argument('--friction', type=float, default=0.8,
                        help='plant friction and the optimiser estimate')
    parser.add_argument('--seed', type=int, default=0, help='terrain and noise seed')
    parser.add_argument('--bisect-every', type=int, default=10,
                        help='also check s* by HiGHS bisection on every n-th sample (0: never)')
    parser.add_argument('--facets', type=int, default=OptimizerSettings().friction_facets,
                        help='sides of the friction polygon (friction_facets, a multiple of 4)')


# --------------------------------------------------------------------------------------------
# Configurations from the course
# --------------------------------------------------------------------------------------------

def sample_course(model, samples: int, interval: float, speed: float, friction: float,
                  seed: int):
    """Drive the rough course; every ``interval`` s record (q, contact angles, quaternion,
    specific force). Returns (list of dicts, course string, distance m)."""
    course = named_course('rough', feature_x=0.3, rough_length=4.0, seed=seed)
    plant = RoverPlant(model, Terrain(course), PlantConfig(friction=friction, seed=seed))
    loop = WheelSpeedLoop(len(model.wheels), limit=model.wheel_torque_limit)
    wheel_idx = [model.movable_joints.index(w.joint) for w in model.wheels]
    period = 0.01
    per_sample = max(int(round(interval / period)), 1)
    out = []
    x0 = plant.base_state().position[0]
    try:
        for k in range(samples * per_sample):
            js = plant.joint_state()
            rates = js.velocity[wheel_idx]
            plant.command_torques(loop.torques(np.full(len(wheel_idx), speed), rates, period))
            plant.advance(period)
            if (k + 1) % per_sample == 0:
                js = plant.joint_state()
                imu = plant.imu()
                out.append(dict(q=dict(zip(js.names, js.position)),
                                angle=plant.contacts().angle.copy(),
                                quat=imu.orientation.copy(),
                                force=imu.linear_acceleration.copy()))
        distance = plant.base_state().position[0] - x0
    finally:
        plant.close()
    return out, course, distance


# --------------------------------------------------------------------------------------------
# The same programmes for HiGHS
# --------------------------------------------------------------------------------------------

class HighsProgrammes:
    """The optimiser's LPs written for ``scipy.optimize.linprog``; variables in units of W,
    force rows in W and moment rows in W * length as in the OSQP path, no regulariser."""

    def __init__(self, opt: TorqueOptimizer):
        self.opt = opt
        s = opt.settings
        self.poly = contact_law('coulomb').friction_rows(s.friction_facets,
                                                         s.lateral_friction_ratio)
        self.n = opt.n

    def _rows(self, eq, mu, extra):
        n, k = self.n, len(self.poly)
        a, b, weight = self.opt._scaled(eq)
        n_var = 3 * n + extra
        a_eq = np.hstack([a, np.zeros((a.shape[0], extra))])
        fric = np.zeros((n * k, n_var))
        for i in range(n):
            r = i * k + np.arange(k)
            fric[r, i] = -mu
            fric[r, n + i] = self.poly[:, 0]
            fric[r, 2 * n + i] = self.poly[:, 1]
        t_lo, t_hi = self.opt._torque_bounds(weight)
        bounds = ([(0.0, None)] * n + list(zip(t_lo, t_hi)) + [(None, None)] * n
                  + [(None, None)] * extra)
        return a_eq, b, fric, bounds

    def traction_sum(self, eq, mu):
        """min sum |T| + lateral_weight sum |L| (u >= |T|, v >= |L|)."""
        n = self.n
        a_eq, b, fric, bounds = self._rows(eq, mu, 2 * n)
        aux = np.zeros((4 * n, 5 * n))
        for blk, (var, off) in enumerate(((n, 3 * n), (n, 3 * n), (2 * n, 4 * n),
                                          (2 * n, 4 * n))):
            r = blk * n + np.arange(n)
            aux[r, var + np.arange(n)] = 1.0 if blk % 2 == 0 else -1.0
            aux[r, off + np.arange(n)] = -1.0
        c = np.concatenate([np.zeros(3 * n), np.ones(n),
                            self.opt.settings.lateral_weight * np.ones(n)])
        bounds = bounds[:3 * n] + [(0.0, None)] * (2 * n)
        return dict(c=c, A_ub=np.vstack([fric, aux]), b_ub=np.zeros(len(fric) + 4 * n),
                    A_eq=a_eq, b_eq=b, bounds=bounds, method='highs')

    def ratio_step(self, eq, s_k, weights):
        """P(s_k): min z s.t. e.(T, L) - s_k N - w z <= 0."""
        n, k = self.n, len(self.poly)
        a_eq, b, fric, bounds = self._rows(eq, s_k, 1)
        fric[:, 3 * n] = -np.repeat(np.maximum(weights, 1e-3), k)
        c = np.zeros(3 * n + 1)
        c[3 * n] = 1.0
        return dict(c=c, A_ub=fric, b_ub=np.zeros(len(fric)), A_eq=a_eq, b_eq=b,
                    bounds=bounds, method='highs')

    def feasible(self, eq, mu):
        prog = self.traction_sum(eq, mu)
        prog['c'] = np.zeros_like(prog['c'])
        return linprog(**prog).status == 0


def highs_required_friction(progs: HighsProgrammes, eq, s0, n0, tol, max_iter, times):
    """The Dinkelbach iteration of the OSQP path, each LP by HiGHS; appends call times."""
    n = progs.n
    s_k, n_prev = s0, n0
    best = math.inf
    for k in range(max_iter):
        prog = progs.ratio_step(eq, s_k, n_prev)
        t0 = time.perf_counter()
        res = linprog(**prog)
        times.append(time.perf_counter() - t0)
        if res.status != 0:
            return None
        x = res.x
        s_new = float(friction_gauge(progs.poly, x[:n], x[n:2 * n], x[2 * n:3 * n],
                                     1e-3).max())
        best = min(best, s_new)
        z = float(x[3 * n])
        if z >= -tol and (k > 0 or z <= tol):
            break
        if k > 0 and s_k - s_new <= tol * max(1.0, s_new):
            break
        s_k, n_prev = s_new, np.maximum(x[:n], 0.0)
    return best


def highs_bisection(progs: HighsProgrammes, eq, hi=3.0, tol=1e-5) -> float:
    lo = 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if progs.feasible(eq, mid):
            hi = mid
        else:
            lo = mid
    return hi


# --------------------------------------------------------------------------------------------
# Run
# --------------------------------------------------------------------------------------------

def _pct(values, q):
    return float(np.percentile(values, q)) if len(values) else math.nan


def run(args):
    model = load_rover('rocker_bogie_6w')
    qs = QuasiStaticModel(model)
    t0 = time.perf_counter()
    samples, course, distance = sample_course(model, args.samples, args.interval, args.speed,
                                              args.friction, args.seed)
    drive_time = time.perf_counter() - t0

    eqs, model_times, model_cpu = [], [], []
    for smp in samples:
        t1, c1 = time.perf_counter(), time.thread_time()
        up = up_from_quaternion(smp['quat'])
        eqs.append(qs.equilibrium(smp['q'], smp['angle'], up,
                                  load_per_unit_mass(up, smp['force'])))
        model_times.append(time.perf_counter() - t1)
        model_cpu.append(time.thread_time() - c1)

    settings = OptimizerSettings(friction=args.friction, friction_facets=args.facets)
    per_objective = {}
    solutions = {}
    for objective in OBJECTIVES:
        opt = TorqueOptimizer(qs, replace(settings, objective=objective))
        walls, complete, cpu, internal, statuses = [], [], [], [], {}
        sols = []
        for eq in eqs:
            c1 = time.thread_time()
            sol = opt.solve(eq)
            cpu.append(time.thread_time() - c1)
            sols.append(sol)
            complete.append(sol.wall_time)
            walls.extend(sol.solve_walls)
            internal.extend(sol.solve_times)
            statuses[sol.status] = statuses.get(sol.status, 0) + 1
        solutions[objective] = sols
        per_objective[objective] = dict(
            solve_median_us=1e6 * _pct(walls, 50), solve_p99_us=1e6 * _pct(walls, 99),
            osqp_internal_median_us=1e6 * _pct(internal, 50),
            complete_median_ms=1e3 * _pct(complete, 50),
            complete_p99_ms=1e3 * _pct(complete, 99),
            complete_cpu_median_ms=1e3 * _pct(cpu, 50),
            solves_per_optimisation=len(walls) / len(eqs),
            osqp_iterations_per_optimisation=float(np.mean([x.iterations for x in sols])),
            statuses=statuses)

    # HiGHS on the same programmes, side by side.
    opt = TorqueOptimizer(qs, settings)
    progs = HighsProgrammes(opt)
    lp_times, lp_err, ratio_times, ratio_complete, ratio_err, bisect_err = [], [], [], [], [], []
    lp_cpu = []
    lp_sols = solutions['min_traction_sum']
    ratio_sols = solutions['min_friction_ratio']
    s_prev, n_prev = 1.0, np.full(opt.n, 1.0 / opt.n)
    s = opt.settings
    for k, eq in enumerate(eqs):
        w = eq.weight
        sol = lp_sols[k]
        if sol.status == 'optimal':
            prog = progs.traction_sum(eq, args.friction)
            t1, c1 = time.perf_counter(), time.thread_time()
            res = linprog(**prog)
            lp_times.append(time.perf_counter() - t1)
            lp_cpu.append(time.thread_time() - c1)
            if res.status == 0:
                mine = (np.abs(sol.traction).sum()
                        + s.lateral_weight * np.abs(sol.lateral).sum()) / w
                lp_err.append(abs(mine - res.fun))
        calls = []
        ref = highs_required_friction(progs, eq, s_prev, n_prev, s.ratio_tolerance,
                                      s.max_ratio_iterations, calls)
        ratio_times.extend(calls)
        ratio_complete.append(sum(calls))
        rs = ratio_sols[k]
        if ref is not None and rs.status in ('optimal', 'friction_limited'):
            ratio_err.append(abs(ref - rs.required_friction))
            s_prev, n_prev = ref, np.maximum(rs.normal / w, 0.0)
            if args.bisect_every and k % args.bisect_every == 0:
                bisect_err.append(abs(highs_bisection(progs, eq) - rs.required_friction))

    # Equal torques against the optimum.
    ratios, equal_infeasible = [], 0
    for k, eq in enumerate(eqs):
        rs = ratio_sols[k]
        if rs.status != 'optimal' or rs.required_friction < 1e-3:
            continue
        equal = opt.evaluate(eq, pattern=np.ones(opt.n))
        if not math.isfinite(equal.required_friction):
            equal_infeasible += 1
            continue
        ratios.append(equal.required_friction / rs.required_friction)

    lp_median = _pct(lp_times, 50)
    ratio_call_median = _pct(ratio_times, 50)
    osqp_lp = per_objective['min_traction_sum']['solve_median_us'] * 1e-6
    osqp_ratio = per_objective['min_friction_ratio']['solve_median_us'] * 1e-6
    osqp_ratio_complete = per_objective['min_friction_ratio']['complete_median_ms'] * 1e-3
    all_solve_medians = [v['solve_median_us'] for v in per_objective.values()]
    all_complete = [v['complete_median_ms'] for v in per_objective.values()]
    agreement = max([max(lp_err, default=0.0), max(ratio_err, default=0.0),
                     max(bisect_err, default=0.0)])
    figures = {
        'samples': len(eqs), 'course': course, 'distance_m': round(distance, 3),
        'interval_s': args.interval, 'drive_wall_s': round(drive_time, 2),
        'model_rows_median_us': round(1e6 * _pct(model_times, 50), 1),
        'model_rows_cpu_median_us': round(1e6 * _pct(model_cpu, 50), 1),
        'friction_facets': args.facets,
        'objectives': {k: {kk: (round(vv, 3) if isinstance(vv, float) else vv)
                           for kk, vv in v.items()} for k, v in per_objective.items()},
        'highs_lp_median_us': round(1e6 * lp_median, 1),
        'highs_lp_cpu_median_us': round(1e6 * _pct(lp_cpu, 50), 1),
        'highs_lp_p99_us': round(1e6 * _pct(lp_times, 99), 1),
        'highs_ratio_lp_median_us': round(1e6 * ratio_call_median, 1),
        'highs_ratio_complete_median_ms': round(1e3 * _pct(ratio_complete, 50), 3),
        'speedup_lp_per_solve': round(lp_median / osqp_lp, 2),
        'speedup_ratio_per_solve': round(ratio_call_median / osqp_ratio, 2),
        'speedup_ratio_complete': round(_pct(ratio_complete, 50) / osqp_ratio_complete, 2),
        'agreement_lp_max': float(f'{max(lp_err, default=0.0):.3g}'),
        'agreement_lp_median': float(f'{_pct(lp_err, 50):.3g}'),
        'agreement_ratio_dinkelbach_max': float(f'{max(ratio_err, default=0.0):.3g}'),
        'agreement_ratio_bisection_max': float(f'{max(bisect_err, default=0.0):.3g}'),
        'lp_compared': len(lp_err), 'ratio_compared': len(ratio_err),
        'bisection_compared': len(bisect_err),
        'equal_over_optimal_mean': round(float(np.mean(ratios)), 3) if ratios else None,
        'equal_over_optimal_worst': round(float(np.max(ratios)), 3) if ratios else None,
        'equal_torques_cannot_hold': equal_infeasible,
        'required_friction_median': round(float(np.median(
            [r.required_friction for r in ratio_sols])), 4),
        'required_friction_max': round(float(np.max(
            [r.required_friction for r in ratio_sols])), 4),
    }
    figures['goal_solve_median_200us'] = bool(max(all_solve_medians) <= GOAL_SOLVE_US)
    figures['goal_complete_median_2ms'] = bool(max(all_complete) <= GOAL_COMPLETE_MS)
    figures['goal_10x_faster_than_highs'] = bool(
        min(figures['speedup_lp_per_solve'], figures['speedup_ratio_per_solve'])
        >= GOAL_SPEEDUP)
    figures['goal_10x_faster_than_highs_complete'] = bool(
        figures['speedup_ratio_complete'] >= GOAL_SPEEDUP)
    figures['goal_agreement_1e-3'] = bool(agreement <= GOAL_AGREEMENT)
    return _table(figures), figures


def _table(f) -> str:
    lines = [f'{f["samples"]} configurations of {f["course"]!r} over {f["distance_m"]} m, '
             f'every {f["interval_s"]} s (drive {f["drive_wall_s"]} s wall); model rows '
             f'{f["model_rows_median_us"]} us median ({f["model_rows_cpu_median_us"]} us CPU); '
             f'friction polygon of {f["friction_facets"]} facets',
             '',
             f'{"objective":20s} {"solve med us":>12s} {"p99 us":>9s} {"osqp us":>8s} '
             f'{"complete ms":>11s} {"CPU ms":>7s} {"p99 ms":>7s} {"solves":>6s} {"iter":>5s}'
             '  statuses']
    for name, v in f['objectives'].items():
        lines.append(f'{name:20s} {v["solve_median_us"]:12.1f} {v["solve_p99_us"]:9.1f} '
                     f'{v["osqp_internal_median_us"]:8.1f} {v["complete_median_ms"]:11.3f} '
                     f'{v["complete_cpu_median_ms"]:7.3f} {v["complete_p99_ms"]:7.3f} '
                     f'{v["solves_per_optimisation"]:6.2f} '
                     f'{v["osqp_iterations_per_optimisation"]:5.0f}  {v["statuses"]}')
    lines += [
        '',
        f'HiGHS (scipy linprog), same programmes: traction LP {f["highs_lp_median_us"]} us '
        f'median ({f["highs_lp_cpu_median_us"]} us CPU, p99 {f["highs_lp_p99_us"]}), ratio LP '
        f'{f["highs_ratio_lp_median_us"]} us, complete ratio '
        f'{f["highs_ratio_complete_median_ms"]} ms',
        f'speed-up per solve: traction LP x{f["speedup_lp_per_solve"]}, ratio LP '
        f'x{f["speedup_ratio_per_solve"]}; complete ratio x{f["speedup_ratio_complete"]}',
        f'agreement: LP value / W max {f["agreement_lp_max"]} (median '
        f'{f["agreement_lp_median"]}, {f["lp_compared"]} LPs); s* vs HiGHS Dinkelbach max '
        f'{f["agreement_ratio_dinkelbach_max"]} ({f["ratio_compared"]}), vs HiGHS bisection '
        f'max {f["agreement_ratio_bisection_max"]} ({f["bisection_compared"]})',
        f'required friction over the course: median {f["required_friction_median"]}, max '
        f'{f["required_friction_max"]}; equal torques need x{f["equal_over_optimal_mean"]} '
        f'mean, x{f["equal_over_optimal_worst"]} worst ({f["equal_torques_cannot_hold"]} '
        'configurations they cannot hold at all)',
        '',
        f'goals: solve median <= {GOAL_SOLVE_US:g} us: {f["goal_solve_median_200us"]}; '
        f'complete <= {GOAL_COMPLETE_MS:g} ms: {f["goal_complete_median_2ms"]}; '
        f'>= {GOAL_SPEEDUP:g}x HiGHS per solve: {f["goal_10x_faster_than_highs"]}, per complete '
        f'ratio optimisation: {f["goal_10x_faster_than_highs_complete"]}; agreement <= '
        f'{GOAL_AGREEMENT:g}: {f["goal_agreement_1e-3"]}',
    ]
    return '\n'.join(lines)
