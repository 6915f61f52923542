"""Seed 001's planner on seeded random B-spline terrains: planning time, the least-risk path
against the nominal one, and both driven in the plant with the full stack.

Terrains: ``terrain(seed)``, random control heights (``bspline_terrain``'s ``random``
generator) 0.5 m apart over 5 m x 4 m, peak |z| ``--amplitude``, level at both x-ends, on the
course ``flat:0.5,bspline:<it>,flat:2``. The route: the rover's start (the origin, facing +x),
two sub-goals at x = 2.1 and 3.9 m with seeded y offsets within +-0.3 m, the goal at (6.5, 0)
on the level ground after the patch.

Per terrain, with the six-wheel rover (``--vehicle``) and the planner's defaults (121
candidates: 11 heading offsets at each sub-goal, objective 'risk', margin 0.1):

1. u_nom, the nominal path's peak friction use (the path with every offset zero, planned with
   no friction limit), and u_risk, the least-risk path's (all candidates, no friction limit).
   A terrain counts when u_risk <= ``--gap`` x u_nom (a side path that needs clearly less
   friction exists); the seeds are taken in order until ``--terrains`` count (the skipped
   ones are listed).
2. The friction: the planner's limit mu (1 - margin) halfway between u_risk and u_nom, so the
   nominal path breaks the friction limit and the least-risk one keeps the margin and half
   the gap more. Planned at that friction:
   the plan, its predicted peak friction use, the planning time (wall, this process), the
   candidates evaluated and rejected.
3. In the plant at mu (``tools.goal_run``, lock-stepped, the follower's defaults): the planned
   path, and the nominal path (planned with no limit, so that it is returned). Completed: the
   follower says it arrived (on odometry) within the run's time; arrived: completed with the
   true position within ``goal_run.ARRIVAL`` of the goal. Against the plan's predicted peak
   friction use: the torque optimiser's ``required_friction`` along the driven path (the
   stack's own prediction at the poses it estimates) and the realised friction use of the
   plant's true contact forces, with the share of time a wheel slid (``goal_run``'s
   docstring).

Goals (issue 20): the least-risk path arrives on at least 9 of 10 terrains while the nominal
path fails on at least half; realised peak friction use within 15% of the prediction;
planning at most 2 s per plan with at least 100 candidates.
"""

from __future__ import annotations

import math
from pathlib import Path
import statistics
import sys
import time

import numpy as np
import yaml

from rover_control.tools import goal_run as gr

ROUTE_X = (2.1, 3.9)      # m, the sub-goals' x
GOAL = (6.5, 0.0)         # m
SIDE = 0.3                # m, the sub-goals' largest y offset
NO_LIMIT = 5.0            # friction for 'no friction limit'


def add_arguments(parser):
    parser.add_argument('--terrains', type=int, default=10, help='terrains that count')
    parser.add_argument('--seeds', type=int, default=40, help='seeds tried at most')
    parser.add_argument('--amplitude', type=float, default=0.16,
                        help='peak |z| of the random terrains, m')
    parser.add_argument('--gap', type=float, default=0.8,
                        help='a terrain counts when u_risk <= gap u_nom')
    parser.add_argument('--vehicle', default='rocker_bogie_6w')
    parser.add_argument('--no-plant', action='store_true', help='plans only')
    parser.add_argument('--out', default='runs/bench_planner',
                        help='terrain files and the figure go here')


def terrain(seed: int, amplitude: float) -> dict:
    """The random terrain of ``seed`` (module docstring), as a terrain file's mapping."""
    return {'name': f'random_{seed}',
            'description': f'seeded random terrain {seed} of rover_bench planner',
            'spacing': [0.5, 0.5],
            'generator': {'kind': 'random', 'nx': 11, 'ny': 9, 'amplitude': amplitude,
                          'seed': seed}}


def route(seed: int) -> list:
    """The two sub-goals (x, y) of ``seed``."""
    rng = np.random.default_rng(1000 + seed)
    return [(x, round(float(rng.uniform(-SIDE, SIDE)), 3)) for x in ROUTE_X]


def _progress(text: str):
    print(text, file=sys.stderr, flush=True)


def _plan(run, start):
    t0 = time.perf_counter()
    res = gr.plan_for(run, start)
    return res, time.perf_counter() - t0


def evaluate(seed: int, args, folder: Path) -> dict:
    """Parts 1-3 for one seed (module docstring)."""
    path = folder / f'random_{seed}.yaml'
    path.write_text(yaml.safe_dump(terrain(seed, args.amplitude)))
    course = f'flat:0.5,bspline:{path},flat:2'
    waypoints = tuple(route(seed))
    start = (0.0, 0.0, 0.0)
    base = dict(vehicle=args.vehicle, course=course, goal=GOAL, waypoints=waypoints)
    nominal_run = gr.GoalRun(name='nominal', friction=NO_LIMIT,
                             planner={'offset_count': 1}, **base)
    res_nom, _ = _plan(nominal_run, start)
    best_run = gr.GoalRun(name='least-risk', friction=NO_LIMIT, **base)
    res_best, _ = _plan(best_run, start)
    out = {'seed': seed, 'course': course, 'waypoints': [list(w) for w in waypoints]}
    if res_nom.plan is None or res_best.plan is None:
        out['skipped'] = (f'no path even without a friction limit: '
                          f'{(res_nom if res_nom.plan is None else res_best).message}')
        return out
    u_nom, u_risk = res_nom.plan.peak_friction_use, res_best.plan.peak_friction_use
    out.update(u_nominal=round(u_nom, 4), u_least_risk=round(u_risk, 4))
    if u_risk > args.gap * u_nom:
        out['skipped'] = f'no side path clearly better: u_risk {u_risk:.3f} > {args.gap:g} u_nom'
        return out
    usable = res_best.limit / NO_LIMIT          # 1 - margin: the share of mu a wheel may use
    mu = 0.5 * (u_risk + u_nom) / usable
    out['friction'] = round(mu, 4)
    run = gr.GoalRun(name='least-risk', friction=mu, **base)
    res, wall = _plan(run, start)
    out['planning'] = {'wall_s': round(wall, 3),
                       'planner_s': round(res.times.get('total', wall), 3),
                       'candidates': res.tried, 'rejected': dict(res.rejected),
                       'feasible': res.count('feasible')}
    out['nominal_breaks_limit'] = bool(u_nom > res.limit)
    nominal_here = next((c for c in res.candidates if all(o == 0.0 for o in c.offsets)), None)
    out['nominal_status'] = None if nominal_here is None else (
        f'{nominal_here.status}' + (f' ({nominal_here.reason} at {nominal_here.where:.2f} m)'
                                    if nominal_here.status == 'rejected' else ''))
    if res.plan is None:
        out['plan'] = None
        out['message'] = res.message
        return out
    out['plan'] = {'peak_friction_use': round(res.plan.peak_friction_use, 4),
                   'length_m': round(res.plan.length, 3), 'energy_j': round(res.plan.energy, 2),
                   'offsets': [round(o, 3) for o in res.plan.offsets]}
    if args.no_plant:
        return out
    for key, r in (('least_risk', gr.GoalRun(name='least-risk', friction=mu, **base)),
                   ('nominal', gr.GoalRun(name='nominal', friction=mu,
                                          planner={'offset_count': 1, 'friction': NO_LIMIT},
                                          **base))):
        t0 = time.perf_counter()
        s = gr.run_goal(r)
        s['wall_s'] = round(time.perf_counter() - t0, 1)
        _progress(f'  seed {seed} {key}: {s["outcome"]}, {s.get("final_error_m", math.nan):.3f} m '
                  f'off, realised peak friction use {s.get("friction_use_peak")} '
                  f'({s["wall_s"]:.0f} s)')
        out[key] = s
    return out


def run(args):
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    counted, skipped = [], []
    for seed in range(args.seeds):
        if len(counted) >= args.terrains:
            break
        _progress(f'seed {seed} ...')
        r = evaluate(seed, args, folder)
        if 'skipped' in r:
            _progress(f'  seed {seed}: skipped, {r["skipped"]}')
            skipped.append({'seed': seed, 'why': r['skipped']})
            continue
        counted.append(r)
    figures = {'amplitude_m': args.amplitude, 'gap': args.gap, 'vehicle': args.vehicle,
               'terrains': [_public(r) for r in counted], 'skipped': skipped}
    figures['summary'] = _summary(counted, args.no_plant)
    if counted and not args.no_plant:
        fig = folder / 'planner_paths.png'
        _plot(fig, counted)
        figures['figure'] = str(fig)
    return _table(figures), figures


def _public(r: dict) -> dict:
    out = dict(r)
    for key in ('least_risk', 'nominal'):
        if key in out:
            out[key] = {k: v for k, v in gr.public(out[key]).items() if k != 'rejected'}
    return out


def _arrived(s: dict) -> bool:
    return s.get('outcome') == 'arrived' and s.get('final_error_m', math.inf) <= gr.ARRIVAL


def _ratio(a, b):
    return None if a is None or b is None or not b else round(a / b - 1.0, 3)


def _summary(counted: list, no_plant: bool) -> dict:
    times = [r['planning']['planner_s'] for r in counted if 'planning' in r]
    out = {'terrains': len(counted),
           'planned': sum(1 for r in counted if r.get('plan')),
           'nominal_breaks_limit': sum(1 for r in counted if r.get('nominal_breaks_limit')),
           'planning_s_median': round(statistics.median(times), 3) if times else None,
           'planning_s_p95': round(float(np.percentile(times, 95)), 3) if times else None,
           'candidates_min': min((r['planning']['candidates'] for r in counted), default=None),
           'peak_use_ratio_median': None}
    ratios = [r['plan']['peak_friction_use'] / r['u_nominal'] for r in counted if r.get('plan')]
    if ratios:
        out['peak_use_ratio_median'] = round(statistics.median(ratios), 3)
    if no_plant:
        return out
    for key in ('least_risk', 'nominal'):
        runs = [r[key] for r in counted if key in r]
        out[f'{key}_completed'] = sum(s.get('outcome') == 'arrived' for s in runs)
        out[f'{key}_arrived'] = sum(_arrived(s) for s in runs)
    errs = [r['least_risk']['final_error_m'] for r in counted
            if r.get('least_risk', {}).get('outcome') == 'arrived']
    out['least_risk_final_error_m_median'] = round(statistics.median(errs), 3) if errs else None
    out['least_risk_final_error_m_max'] = round(max(errs), 3) if errs else None
    required, realised = [], []
    for r in counted:
        s, plan = r.get('least_risk'), r.get('plan')
        if s and plan:
            required.append(_ratio(s.get('required_friction_peak'), plan['peak_friction_use']))
            realised.append(_ratio(s.get('friction_use_peak'), plan['peak_friction_use']))
    out['required_over_predicted'] = required
    out['realised_over_predicted'] = realised
    out['required_within_15pct'] = sum(d is not None and abs(d) <= 0.15 for d in required)
    out['realised_within_15pct'] = sum(d is not None and abs(d) <= 0.15 for d in realised)
    return out


def _table(f: dict) -> str:
    lines = [f'{f["summary"]["terrains"]} terrains (amplitude {f["amplitude_m"]} m; '
             f'{len(f["skipped"])} seeds skipped: no clearly better side path), '
             f'vehicle {f["vehicle"]}', '',
             '| seed | mu | u_nom | u_plan | plan s | cand. | nominal at mu | least-risk '
             'driven | nominal driven | required | realised (slid) |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for r in f['terrains']:
        plan = r.get('plan') or {}
        lr, nm = r.get('least_risk', {}), r.get('nominal', {})

        def drove(s):
            if not s:
                return '-'
            return f'{s["outcome"]} ({s.get("final_error_m", math.nan):.3f} m)'
        lines.append(
            f'| {r["seed"]} | {r.get("friction", math.nan):.3f} | {r["u_nominal"]:.3f} | '
            f'{plan.get("peak_friction_use", math.nan):.3f} | '
            f'{r.get("planning", {}).get("planner_s", math.nan):.2f} | '
            f'{r.get("planning", {}).get("candidates", "-")} | {r.get("nominal_status")} | '
            f'{drove(lr)} | {drove(nm)} | {lr.get("required_friction_peak", "-")} | '
            f'{lr.get("friction_use_peak", "-")} ({lr.get("sliding_share", "-")}) |')
    s = f['summary']
    lines += ['', ', '.join(f'{k} {v}' for k, v in s.items())]
    return '\n'.join(lines)


def _plot(path: Path, counted: list):
    """Each counted terrain's planned and driven paths (least-risk and nominal), one panel per
    terrain."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from rover_control.planning.course import course_surface
    n = len(counted)
    cols = 2
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(12, 2.9 * rows), squeeze=False)
    for ax, r in zip(axes.flat, counted):
        surface = course_surface(r['course'])
        gx, gy = np.meshgrid(np.linspace(-0.3, 7.0, 300), np.linspace(-2.0, 2.0, 160))
        z = 1000 * surface.derivatives(gx, gy)[0]
        lim = max(float(np.max(np.abs(z))), 1.0)
        ax.imshow(z, origin='lower', extent=(-0.3, 7.0, -2.0, 2.0), cmap='BrBG_r', vmin=-lim,
                  vmax=lim, interpolation='bilinear')
        for key, color in (('least_risk', 'tab:blue'), ('nominal', 'tab:red')):
            s = r.get(key)
            if not s:
                continue
            p, d = np.asarray(s['planned_xy']), np.asarray(s['driven_xy'])
            ax.plot(d[:, 0], d[:, 1], '-', color=color, lw=2.5, alpha=0.8,
                    label=f'{key}: {s["outcome"]}')
            ax.plot(p[:, 0], p[:, 1], '--', color='k', lw=1.0)
        for w in r['waypoints']:
            ax.plot(*w, 'ko', mfc='none')
        ax.plot(*GOAL, 'k*', ms=10)
        ax.set_title(f'seed {r["seed"]}, mu {r["friction"]:.3f}', fontsize=9)
        ax.set_aspect('equal')
        ax.legend(fontsize=7, loc='lower left')
    for ax in list(axes.flat)[n:]:
        ax.axis('off')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
