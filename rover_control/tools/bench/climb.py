"""How close to the physical limit: the lowest friction at which the full stack climbs.

For each vehicle (``--vehicle``, comma separated; with two, a side-by-side comparison), for
obstacles scaled to its wheel diameter D (``OBSTACLES``: steps of 0.5, 1, 1.5 and 2 D, seed
000's 70 degree ramp of 2 D, slopes of 15, 25 and 30 degrees, the 3D hills), laid
``APPROACH_GAP`` ahead of its front wheels, and for each mode (``speed_pi`` without
feedforward, the baseline; ``lq`` with the torque optimiser's feedforward), a bisection over the
wheel-ground friction finds the lowest at which the whole stack (the five node classes,
rover_control.tools.inprocess: the same code as the processes, wired without DDS, lock-step)
gets the rover across at ``--speed``, with the vehicle file's motor limit as the torque clamp.
Where the rover does not cross at the bracket's top, a ladder of lower frictions is tried first
(a wheel can wedge in a step's corner above friction 1); every failed run reports where it
ended and what held it (``end_state``). Reported per crossing: peak wheel torque and the
lateral-to-forward speed ratio. Seed 000's claims (``SEED_CLAIMS``) are run once each at the
seed's friction with its LP (``min_traction_sum``).

The quasi-static bound of an obstacle is the lowest friction at which ANY contact forces and
torque distribution could hold the rover at every configuration of the climb, taken along the
path the rover actually took in the lowest-friction crossing (sampled every 0.1 s; the maximum
over the path; with several modes crossing, the path that needs least):
``rover_control.optimization.contact_bound``, the torque optimiser's ``min_friction_ratio``
question (zero acceleration, motor limits included) asked of the contacts the plant reports, every
pybullet contact point of every link (``RoverPlant.contact_points``), not one contact per wheel at
a contact angle. So a wheel on the floor and against a tall step's wall at once touches at two
places, a wheel in the air at none, and a bogie on the step's edge carries force at the
plant's body friction, kinetic (against its motion) while it slides. Reported: climb / bound
per obstacle and mode.

Set aside, and counted: samples with a passive joint within ``LIMIT_MARGIN`` of its limit (the
stop's reaction is not modelled), and transients, samples that need more friction than the
path was driven at: the rover passed through them at that friction, so it was not standing in
equilibrium there (momentum carried it; a rover rocking onto four wheels on a tall step). The
maximum with them is printed beside the bound.

Beside it, for comparison, the previous bound: the optimiser's own one-contact model over the
samples it describes (every wheel down, each at one place, the plant's
``normal_coherence`` >= ``COHERENCE_MIN``, no other link on the ground). On the tall steps
that model leaves out exactly the hard part of the climb (a wheel at two places, wheels in the
air, the bogies dragged over the edge), so its maximum is far below what any controller
needs there.

A physically impossible climb (no crossing at the top of the bracket) is reported as such. A
crossing at a friction below the bound (beyond the bisection's resolution) proves that the
quasi-static model does not describe that climb: the bound is reported invalid there and the
goal cannot be claimed.
The jobs run on two worker processes (two cores), each in its own ROS domain.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import time

COHERENCE_MIN = 0.99   # a wheel's |sum Fn n| / sum Fn at or above this: one contact
TOUCHING = 1e-3        # m: a contact point at most this far from the ground counts as touching
LIMIT_MARGIN = 0.02    # rad: a passive joint this close to a limit may rest on its stop
BOUND_HIGH = 5.0       # the bound's bisection bracket top (friction)
BOUND_TOLERANCE = 1e-3  # the bound's bisection resolution (friction)
LADDER = 0.7           # not crossing at the bracket's top: try again at 0.7 x the friction
RAMP_DEG = 70.0        # seed 000's discontinuity: a 70 degree ramp two wheel diameters high


APPROACH_GAP = 0.13     # m of level ground between the front wheels' rims and the obstacle


def _ramp(d: float) -> str:
    return f'slope:{RAMP_DEG:g}:{2.0 * d / math.tan(math.radians(RAMP_DEG)):.4f},flat:1.0'


# name -> the course after the approach for a wheel diameter d (m): steps and the ramp scale with
# d; the slopes do not; the 3D hills (crossing waves and a 10 degree lateral tilt,
# rover_sim.terrain) have a peak height of 2 d / 3 and bumps about 5 d long (0.08 m and 0.6 m
# for 0.12 m wheels)
OBSTACLES = {
    'step_0.5D': lambda d: f'step:{0.5 * d:g},flat:1.0',
    'step_1.0D': lambda d: f'step:{1.0 * d:g},flat:1.0',
    'step_1.5D': lambda d: f'step:{1.5 * d:g},flat:1.0',
    'step_2.0D': lambda d: f'step:{2.0 * d:g},flat:1.0',
    'ramp70_2D': _ramp,
    'slope_15': lambda d: 'slope:15:1.0,flat:0.8',
    'slope_25': lambda d: 'slope:25:1.0,flat:0.8',
    'slope_30': lambda d: 'slope:30:1.0,flat:0.8',
    'hills': lambda d: f'hills:2.0:{2.0 * d / 3.0:.4g}:{5.0 * d:.4g}:7:10,flat:0.5',
}
MODES = {'speed_pi': ('speed_pi', False), 'lq_ff': ('lq', True)}
# Seed 000's claims for its five-wheel rover, each tried at the seed's friction with the seed's
# torque distribution (the optimiser's min_traction_sum LP) and lq + feedforward:
# obstacle -> (friction, peak wheel torque claimed, N m)
SEED_CLAIMS = {'ramp70_2D': (0.5, 0.8), 'hills': (0.7, 2.6)}


def obstacle_course(name: str, model) -> str:
    """The course string of obstacle ``name`` for a vehicle (RoverModel): the obstacle, scaled
    to its wheel diameter, ``APPROACH_GAP`` ahead of its front wheels' rims at the start
    (0.45 m ahead of base_link for the six-wheel rover)."""
    front = float(max(model.wheel_centres()[:, 0])) + model.wheel_radius
    return f'flat:{front + APPROACH_GAP:.3g},' + OBSTACLES[name](2.0 * model.wheel_radius)


def add_arguments(parser):
    from rover_control.model.description import DEFAULT_VEHICLE
    parser.add_argument('--vehicle', default=DEFAULT_VEHICLE,
                        help='vehicle file name(s) in config/vehicles/, comma separated: with '
                             'two, a side-by-side comparison table too')
    parser.add_argument('--obstacles', default=','.join(OBSTACLES),
                        help='which obstacles (comma separated)')
    parser.add_argument('--modes', default=','.join(MODES), help='speed_pi, lq_ff')
    parser.add_argument('--speed', type=float, default=0.1, help='commanded speed, m/s')
    parser.add_argument('--low', type=float, default=0.1, help='bracket low friction')
    parser.add_argument('--high', type=float, default=1.6, help='bracket high friction')
    parser.add_argument('--tolerance', type=float, default=0.02,
                        help='bisection stops at this friction interval')
    parser.add_argument('--stuck-time', type=float, default=10.0, help='simulated s')
    parser.add_argument('--no-seed-claims', action='store_true',
                        help="skip the runs at seed 000's frictions (ramp70_2D, hills)")


def _attempt(vehicle: str, course: str, mode: str, feedforward: bool, friction: float,
             speed: float, stuck_time: float, keep_path: bool, objective: str = None) -> dict:
    """One full-stack run (in-process, lock-step) of ``vehicle`` over ``course``. The traction
    controller's torque clamp and the torque optimiser's bounds are the vehicle file's motor
    limit (the nodes' defaults, 3 N m, are an operator's clamp); ``objective`` sets the torque
    optimiser's (None: its default)."""
    from rover_control.model.description import load_rover
    from rover_control.tools.scenario import run_scenario, Scenario
    limit = load_rover(vehicle).wheel_torque_limit
    params = {'traction_controller': {'torque_limit': limit},
              'torque_optimizer': {'torque_min': -limit, 'torque_max': limit}}
    if objective is not None:
        params['torque_optimizer']['objective'] = objective
    sc = Scenario(name='climb', course=course, friction=friction, mode=mode,
                  feedforward=feedforward, speed=speed, stuck_time=stuck_time,
                  max_time=120.0, transport='inprocess', vehicle=vehicle, params=params)
    contacts = {}

    def hook(stamp, plant):
        sample = plant.contacts()
        points = [{'link': c.link, 'wheel': c.wheel, 'point': c.point.tolist(),
                   'normal': c.normal.tolist(), 'velocity': c.velocity.tolist()}
                  for c in plant.contact_points() if c.distance <= TOUCHING]
        contacts[round(stamp, 4)] = (sample.normal_coherence, sample.body_contacts, points,
                                     plant.config.body_friction)
    summary = run_scenario(sc, '/tmp/rover_bench_climb', outputs=False,
                           contacts_hook=hook if keep_path else None)
    table = summary.pop('table')
    out = {k: summary[k] for k in ('outcome', 'crossed', 'time_s', 'mean_abs_slip',
                                   'peak_torque_Nm', 'lateral_to_forward', 'energy_per_m_J',
                                   'real_time_factor')}
    if keep_path:
        out['path'] = _path(table, contacts, vehicle)
        out['end'] = end_state(out['path'], float(table['x'][-1]), vehicle)
    return out


def end_state(path: list, x: float, vehicle: str = None) -> dict:
    """Where a run ended and what held it (from the last sample of its path): base_link's x
    (m), the links other than wheels touching the ground (a chassis or leg on an edge: the
    rover high-centred), the wheels touching, and the passive joints at a stop."""
    from rover_control.model.description import DEFAULT_VEHICLE, load_rover
    model = load_rover(vehicle or DEFAULT_VEHICLE)
    last = next((s for s in reversed(path) if s.get('points') is not None), None)
    if last is None:
        return {'x_m': round(x, 3), 'links': [], 'wheels': [], 'at_stop': []}
    wheels = {w.link for w in model.wheels}
    touching = {p['link'] for p in last['points']}
    return {'x_m': round(x, 3), 'links': sorted(touching - wheels),
            'wheels': sorted(touching & wheels), 'at_stop': at_joint_limit(last['q'], model)}


def modelled(coherence, body_contacts: int) -> bool:
    """Whether the quasi-static one-contact-per-wheel model describes a period: every wheel on
    the ground (NaN coherence: in the air) touching it at one place, no other link on it."""
    return body_contacts == 0 and all(c >= COHERENCE_MIN for c in coherence)   # NaN: False


def at_joint_limit(q: dict, model) -> list:
    """The passive joints within ``LIMIT_MARGIN`` of a limit in ``q`` (their stops can carry a
    torque the quasi-static models leave out)."""
    out = []
    for name, joint in model.joints.items():
        if joint.kind != 'passive' or name not in q:
            continue
        lo = joint.lower if joint.lower is not None else -math.inf
        hi = joint.upper if joint.upper is not None else math.inf
        if q[name] <= lo + LIMIT_MARGIN or q[name] >= hi - LIMIT_MARGIN:
            out.append(name)
    return out


def _path(table, contacts: dict, vehicle: str = None, every: float = 0.1) -> list:
    """Samples of the climb for the bound: time, joint angles, true contact angles and flags,
    attitude quaternion (ground truth), whether the one-contact model describes it, the
    contact points and the body friction (``contacts``: {stamp: (normal_coherence,
    body_contacts, points, body_friction)} from the plant), every ``every`` s."""
    import numpy as np

    from rover_control.model.description import DEFAULT_VEHICLE, load_rover
    joints = load_rover(vehicle or DEFAULT_VEHICLE).movable_joints
    t = table['t']
    keep, last = [], -math.inf
    for i in range(len(t)):
        if (t[i] - last >= every and np.all(np.isfinite(table['angle_true'][i]))
                and np.all(np.isfinite(table['joint_pos'][i]))):
            keep.append(i)
            last = t[i]
    out = []
    for i in keep:
        seen = contacts.get(round(float(t[i]), 4))
        out.append({'t': float(t[i]), 'q': dict(zip(joints, table['joint_pos'][i].tolist())),
                    'angles': table['angle_true'][i].tolist(),
                    'in_contact': (table['in_contact'][i] > 0.5).tolist(),
                    'orientation': table['orientation'][i].tolist(),
                    'modelled': seen is not None and modelled(*seen[:2]),
                    'points': None if seen is None else seen[2],
                    'body_friction': None if seen is None else seen[3]})
    return out


def one_contact_bound(path: list, vehicle: str = None) -> tuple:
    """The torque optimiser's ``min_friction_ratio`` (one contact per wheel, true contact
    angles) over the path's samples that model describes (``modelled``): the bound before the
    contact-point model, kept beside it. Returns (max, samples used, samples set aside)."""
    import numpy as np

    from rover_control.model.description import DEFAULT_VEHICLE, load_rover
    from rover_control.optimization.torque_optimizer import OptimizerSettings, TorqueFeedforward
    model = load_rover(vehicle or DEFAULT_VEHICLE)
    ff = TorqueFeedforward(model, OptimizerSettings(objective='min_friction_ratio',
                                                    friction=5.0), acceleration_weight=0.0)
    worst, used, aside = 0.0, 0, 0
    for sample in path:
        if not sample['modelled']:
            aside += 1
            continue
        # pybullet's contact point of a wheel pressed against a vertical wall can sit a hair
        # below the wheel centre (angle just past pi/2): that is the wall, pi/2.
        angles = np.clip(sample['angles'], -0.5 * math.pi, 0.5 * math.pi)
        sol = ff(sample['q'], angles, sample['orientation'], None,
                 in_contact=sample['in_contact'])
        if math.isfinite(sol.required_friction):
            worst = max(worst, sol.required_friction)
            used += 1
    return worst, used, aside


def _bound(path: list, friction: float, vehicle: str = None) -> dict:
    """The quasi-static bound along a path driven at wheel friction ``friction``: the max over
    its samples of the least wheel friction at which any contact forces hold the rover with
    the contacts the plant reported (``rover_control.optimization.contact_bound``: every contact
    point of every link, body links at the plant's body friction, motor limits, gravity only).

    Set aside, and counted: samples with a passive joint at a limit (the stop's reaction is
    not modelled), and transients, samples that need more than ``friction`` (the rover passed
    through them at ``friction``, so it was not standing in equilibrium there: momentum
    carried it; infinite when nothing can hold it). Returns {'bound', 'worst_t' (s),
    'worst_links', 'used', 'at_limit', 'transient', 'with_transients' (the max over those
    too, inf when one cannot be held at all), 'one_contact': (max, used, set aside)}."""
    from types import SimpleNamespace

    from rover_control.model.description import DEFAULT_VEHICLE, load_rover
    from rover_control.optimization.contact_bound import least_wheel_friction
    from rover_control.optimization.quasi_static import QuasiStaticModel, up_from_quaternion
    model = load_rover(vehicle or DEFAULT_VEHICLE)
    qs = QuasiStaticModel(model)
    out = {'bound': 0.0, 'worst_t': None, 'worst_links': [], 'used': 0, 'at_limit': 0,
           'transient': 0, 'with_transients': 0.0}
    for sample in path:
        if not sample.get('points'):
            continue
        if at_joint_limit(sample['q'], model):
            out['at_limit'] += 1
            continue
        points = [SimpleNamespace(**p) for p in sample['points']]
        mu = least_wheel_friction(qs, sample['q'], points,
                                  up_from_quaternion(sample['orientation']),
                                  model.wheel_torque_limit, sample['body_friction'],
                                  high=BOUND_HIGH, tolerance=BOUND_TOLERANCE)
        out['with_transients'] = max(out['with_transients'], mu)
        if mu > friction + BOUND_TOLERANCE:
            out['transient'] += 1
            continue
        out['used'] += 1
        if mu > out['bound']:
            out.update(bound=mu, worst_t=sample.get('t'),
                       worst_links=sorted({p.link for p in points}))
    out['one_contact'] = one_contact_bound(path, vehicle)
    return out


def _bisect(vehicle: str, name: str, course: str, mode_name: str, args, report) -> dict:
    mode, feedforward = MODES[mode_name]
    t0 = time.monotonic()
    runs = []

    def attempt(mu, keep_path=False):
        r = _attempt(vehicle, course, mode, feedforward, mu, args.speed, args.stuck_time,
                     keep_path)
        runs.append((mu, r['outcome']))
        end = r.get('end')
        where = ('' if r['crossed'] or end is None else
                 f', at x {end["x_m"]:.2f} m' + (f' on {"/".join(end["links"])}'
                                                 if end['links'] else ''))
        report(f'{vehicle} {name} {mode_name}: mu {mu:.3f} -> {r["outcome"]}{where} '
               f'({r["time_s"]} s sim, {r["real_time_factor"]}x)')
        return r
    hi, lo = args.high, args.low
    # The bracket's top first; where the rover does not cross there, down a ladder of
    # frictions (x LADDER each) to the bracket's bottom: a rover that tips or stalls at high
    # friction (more traction than its suspension can take) may still cross lower. Such a
    # climb is reported (stuck_above): the bisection below the first crossing assumes only
    # that the frictions between it and the bottom are monotone.
    best, stuck_above = None, []
    mu = hi
    while mu >= lo - 1e-9:
        r = attempt(mu, keep_path=True)
        if r['crossed']:
            best, hi = r, mu
            break
        stuck_above.append((round(mu, 4), r['outcome'], r['end']))
        mu = round(mu * LADDER, 4)
    if best is None:
        return {'vehicle': vehicle, 'obstacle': name, 'mode': mode_name, 'crossable': False,
                'lowest': None, 'runs': runs, 'stuck_above': stuck_above,
                'wall_s': round(time.monotonic() - t0, 1)}
    while hi - lo > args.tolerance:
        mid = 0.5 * (lo + hi)
        r = attempt(mid, keep_path=True)
        if r['crossed']:
            hi, best = mid, r
        else:
            lo = mid
    path = best.pop('path')
    return {'vehicle': vehicle, 'obstacle': name, 'mode': mode_name, 'crossable': True,
            'lowest': round(hi, 4), 'bracket': [round(lo, 4), round(hi, 4)], 'at_lowest': best,
            'path': path, 'runs': runs, 'stuck_above': stuck_above,
            'wall_s': round(time.monotonic() - t0, 1)}


def _bisection_job(vehicle: str, name: str, mode_name: str, args, report) -> dict:
    from rover_control.model.description import load_rover
    course = obstacle_course(name, load_rover(vehicle))
    res = _bisect(vehicle, name, course, mode_name, args, report)
    res['course'] = course
    if res['crossable']:
        b = _bound(res['path'], res['lowest'], vehicle)
        res['bound_from_path'] = round(b['bound'], 4)
        res['bound_detail'] = {
            'path_friction': res['lowest'],
            'worst_t_s': b['worst_t'], 'worst_links': b['worst_links'],
            'samples_used': b['used'], 'samples_at_joint_limit': b['at_limit'],
            'samples_transient': b['transient'],
            'bound_with_transients': round(b['with_transients'], 4)
            if math.isfinite(b['with_transients']) else None,
            'one_contact_bound': round(b['one_contact'][0], 4),
            'one_contact_samples_used': b['one_contact'][1],
            'one_contact_samples_set_aside': b['one_contact'][2]}
    res.pop('path', None)
    return res


def _seed_claim_job(vehicle: str, name: str, args, report) -> dict:
    """One run at the seed's friction with the seed's LP (min_traction_sum), lq + feedforward."""
    from rover_control.model.description import load_rover
    friction, claimed = SEED_CLAIMS[name]
    course = obstacle_course(name, load_rover(vehicle))
    r = _attempt(vehicle, course, 'lq', True, friction, args.speed, args.stuck_time, False,
                 objective='min_traction_sum')
    report(f'{vehicle} {name} seed claim (min_traction_sum, lq_ff): mu {friction} -> '
           f'{r["outcome"]}, peak torque {r["peak_torque_Nm"]} N m (claimed {claimed})')
    return {'vehicle': vehicle, 'obstacle': name, 'friction': friction,
            'claimed_peak_torque_Nm': claimed, 'course': course, **r}


def _worker(jobs, queue, args, parent: int):
    from rover_control.tools.launching import _die_with_parent, claim_ros_domain, ros_env
    # killed with the parent however it ends (a SIGTERM or SIGKILL to it skips its clean-up in
    # main); the worker's stack is in-process, so that leaves nothing behind
    _die_with_parent(signal.SIGKILL)
    if os.getppid() != parent:
        return        # the parent was gone before the line above
    claim = claim_ros_domain()
    os.environ.update(ros_env(claim.domain_id))

    def report(text):
        queue.put(('progress', text))
    try:
        while True:
            job = jobs.get()
            if job is None:
                break
            kind, vehicle, name, mode_name = job
            try:       # one job failing does not lose the others' (long) bisections
                if kind == 'bisect':
                    queue.put(('result', _bisection_job(vehicle, name, mode_name, args, report)))
                else:
                    queue.put(('seed', _seed_claim_job(vehicle, name, args, report)))
            except Exception as exc:  # noqa: BLE001 - surface it in the parent
                queue.put(('error', f'{vehicle} {name} {mode_name or kind}: {exc!r}'))
    finally:
        queue.put(('done', None))
        claim.release()


def _run_jobs(jobs: list, args) -> tuple:
    """The jobs on two worker processes (two cores, each its own ROS domain); returns
    (results, seed-claim runs, errors)."""
    ctx = mp.get_context('spawn')
    queue, todo = ctx.Queue(), ctx.Queue()
    n_workers = min(2, len(jobs))
    for job in jobs:
        todo.put(job)
    for _ in range(n_workers):
        todo.put(None)
    workers = [ctx.Process(target=_worker, args=(todo, queue, args, os.getpid()))
               for _ in range(n_workers)]
    for w in workers:
        w.start()
    results, seeds, errors, done = [], [], [], 0
    finished = False
    try:
        while done < len(workers):
            kind, payload = queue.get()
            if kind == 'progress':
                print('  ' + payload, flush=True)
            elif kind == 'result':
                results.append(payload)
            elif kind == 'seed':
                seeds.append(payload)
            elif kind == 'error':
                errors.append(payload)
                print('  ERROR ' + payload, flush=True)
            else:
                done += 1
        finished = True
    finally:
        # Interrupted (Ctrl-C): stop the workers at once; SIGTERM reaches rclpy's handler in a
        # worker's in-process stack, which may only end the attempt in progress, so a worker
        # still alive after that is killed: nothing is left behind.
        for w in workers:
            if not finished:
                w.terminate()
            w.join(timeout=10 if finished else 3)
            if w.is_alive():
                w.kill()
                w.join(timeout=3)
    return results, seeds, errors


def _vehicle_table(vehicle: str, names: list, modes: list, results: list, args) -> tuple:
    """One vehicle's lines and {obstacle: entry}: bound, each mode's lowest and ratio."""
    mine = [r for r in results if r['vehicle'] == vehicle]
    # The bound of an obstacle: from the lowest-friction crossing of any mode (the path that
    # needed least), i.e. the smallest path maximum among the modes' crossings.
    bounds, provenance = {}, {}
    for r in mine:
        if r.get('bound_from_path') is not None and (
                r['obstacle'] not in bounds or r['bound_from_path'] < bounds[r['obstacle']]):
            bounds[r['obstacle']] = r['bound_from_path']
            provenance[r['obstacle']] = r
    lines = [f'{vehicle}: lowest friction at which the stack crosses (bisection to '
             f'+-{args.tolerance / 2:g}), {args.speed} m/s; bound = quasi-static limit along '
             'the path; peak torque (N m) and lateral/forward speed at the lowest crossing',
             f'{"obstacle":<12}{"bound":>8}'
             + ''.join(f'{m:>12}{"ratio":>8}{"torque":>8}{"lat/fwd":>8}' for m in modes)]
    table = {}
    for name in names:
        row = f'{name:<12}'
        b = bounds.get(name)
        row += f'{b:>8.3f}' if b is not None else f'{"-":>8}'
        src = provenance.get(name, {})
        entry = {'bound': b, **src.get('bound_detail', {})}
        notes = []
        for m in modes:
            r = next((x for x in mine if x['obstacle'] == name and x['mode'] == m), None)
            if r is not None:
                entry['course'] = r['course']
            if r is not None and r.get('stuck_above'):
                mu, outcome, end = r['stuck_above'][0]
                notes.append(f'{m} did not cross at ' + ', '.join(
                    f'{v[0]:g}' for v in r['stuck_above']) + f'; at {mu:g} {outcome} at x '
                    f'{end["x_m"]:.2f} m, ' + (f'{"/".join(end["links"])} on the ground, '
                                               if end['links'] else '')
                    + (f'{"/".join(end["at_stop"])} at a stop, ' if end['at_stop'] else '')
                    + f'wheels down: {"/".join(end["wheels"]) or "none"}')
            if r is None or not r['crossable']:
                row += f'{"no cross" if r else "error":>12}{"-":>8}{"-":>8}{"-":>8}'
                entry[m] = {'lowest': None, 'ratio': None,
                            'stuck_above': r.get('stuck_above') if r else None}
                continue
            ratio = r['lowest'] / b if b else None
            at = r['at_lowest']
            row += (f'{r["lowest"]:>12.3f}' + (f'{ratio:>8.3f}' if ratio else f'{"-":>8}')
                    + f'{at["peak_torque_Nm"]:>8.2f}'
                    + (f'{at["lateral_to_forward"]:>8.3f}' if at['lateral_to_forward']
                       is not None else f'{"-":>8}'))
            entry[m] = {'lowest': r['lowest'], 'ratio': round(ratio, 3) if ratio else None,
                        'bound_own_path': r.get('bound_from_path'),
                        'peak_torque_Nm': at['peak_torque_Nm'],
                        'lateral_to_forward': at['lateral_to_forward'],
                        'stuck_above': r.get('stuck_above'),
                        'runs': len(r['runs']), 'wall_s': r['wall_s']}
        # A crossing below the bound (beyond the bisection's resolution) proves the bound is
        # not one there: the quasi-static model (gravity only, no momentum) does not describe
        # that climb, and no ratio to it means anything.
        crossed = [entry[m]['lowest'] for m in modes if entry[m]['lowest'] is not None]
        entry['bound_valid'] = (b is not None and bool(crossed)
                                and min(crossed) >= b - args.tolerance)
        if b is not None and crossed and not entry['bound_valid']:
            row += '   bound invalid: crossed below it'
        if 'one_contact_bound' in entry and entry['worst_t_s'] is not None:
            with_t = entry['bound_with_transients']
            one_total = (entry['one_contact_samples_used']
                         + entry['one_contact_samples_set_aside'])
            row += (f'   (worst at {entry["worst_t_s"]:.1f} s of the path at '
                    f'{entry["path_friction"]:.3f}; {entry["samples_transient"]} transients'
                    f' set aside, with them {"inf" if with_t is None else f"{with_t:.3f}"}; '
                    f'{entry["samples_at_joint_limit"]} at a joint limit; one-contact model '
                    f'{entry["one_contact_bound"]:.3f} over {entry["one_contact_samples_used"]}'
                    f' of {one_total} samples)')
        if notes:
            row += '   (' + '; '.join(notes) + ')'
        table[name] = entry
        lines.append(row)
    ratios = [e['lq_ff']['ratio'] for e in table.values()
              if e.get('bound_valid') and e.get('lq_ff', {}).get('ratio') is not None]
    unverifiable = [n for n, e in table.items() if e.get('lq_ff', {}).get('lowest') is not None
                    and not e.get('bound_valid')]
    # crossable geometrically: some mode gets the rover across; lq_ff must cross it too
    not_crossed = [n for n, e in table.items() if 'lq_ff' in e and e['lq_ff']['lowest'] is None
                   and any(e[m]['lowest'] is not None for m in modes if m in e)]
    goal_met = (bool(ratios) and not unverifiable and not not_crossed
                and all(r <= 1.15 for r in ratios))
    lines.append(f'goal: lq_ff within 1.15 of the bound on every obstacle it can cross: '
                 f'{goal_met}' + (f' (worst valid ratio {max(ratios):.3f})' if ratios else '')
                 + (f'; no valid bound for {", ".join(unverifiable)}' if unverifiable else '')
                 + (f'; lq_ff does not cross {", ".join(not_crossed)}, which another mode '
                    'crosses' if not_crossed else ''))
    return lines, {'obstacles': table, 'goal_met': goal_met, 'lq_ff_not_crossed': not_crossed}


def _lowest_any(entry: dict, modes: list):
    """(lowest friction of any mode, that mode) for an obstacle entry, or (None, None)."""
    got = [(entry[m]['lowest'], m) for m in modes if entry.get(m, {}).get('lowest') is not None]
    return min(got) if got else (None, None)


def _comparison(vehicles: list, names: list, modes: list, per: dict) -> tuple:
    """Side by side: per obstacle and vehicle the lowest friction of any mode, the peak torque
    and lateral/forward speed ratio of that crossing, and the bound."""
    head = f'{"obstacle":<12}' + ''.join(
        f'{v[:22]:>24}' for v in vehicles)
    lines = ['comparison: lowest friction (best mode) / peak torque N m / lat/fwd / bound',
             head]
    table = {}
    for name in names:
        row, entry = f'{name:<12}', {}
        for v in vehicles:
            e = per[v]['obstacles'].get(name, {})
            mu, m = _lowest_any(e, modes)
            if mu is None:
                row += f'{"no cross":>24}'
                entry[v] = {'lowest': None}
                continue
            at = e[m]
            b = e.get('bound')
            lat = at['lateral_to_forward']
            cell = (f'{mu:.3f}/{at["peak_torque_Nm"]:.2f}/'
                    + (f'{lat:.3f}' if lat is not None else '-')
                    + (f'/{b:.3f}' if b is not None and e.get('bound_valid') else '/-'))
            row += f'{cell:>24}'
            entry[v] = {'lowest': mu, 'mode': m, 'peak_torque_Nm': at['peak_torque_Nm'],
                        'lateral_to_forward': lat,
                        'bound': b if e.get('bound_valid') else None}
        table[name] = entry
        lines.append(row)
    return lines, table


def run(args):
    from rover_control.model.description import load_rover
    from rover_control.tools.bench.cli import name_list
    vehicles = [v.strip() for v in args.vehicle.split(',') if v.strip()]
    if not vehicles:
        raise SystemExit('--vehicle: name at least one vehicle')
    for v in vehicles:
        load_rover(v)        # a bad name or file fails here, before any worker starts
    names = name_list(args.obstacles, OBSTACLES, 'obstacle')
    modes = name_list(args.modes, MODES, 'mode')
    jobs = [('bisect', v, n, m) for n in names for v in vehicles for m in modes]
    if not args.no_seed_claims:
        jobs += [('seed', v, n, None) for v in vehicles for n in SEED_CLAIMS if n in names]
    results, seeds, errors = _run_jobs(jobs, args)
    if errors and not results:
        raise RuntimeError('; '.join(errors))
    lines, figures = [], {'speed_mps': args.speed, 'tolerance': args.tolerance,
                          'goal_ratio': 1.15, 'vehicles': {}, 'errors': errors}
    for v in vehicles:
        vl, vf = _vehicle_table(v, names, modes, results, args)
        lines += vl + ['']
        figures['vehicles'][v] = vf
    if len(vehicles) > 1:
        cl, ct = _comparison(vehicles, names, modes, figures['vehicles'])
        lines += cl + ['']
        figures['comparison'] = ct
    if seeds:
        lines.append("seed 000's claims, at the seed's friction with its LP (min_traction_sum) "
                     'and lq + feedforward:')
        figures['seed_claims'] = []
        for v in vehicles:
            for name in SEED_CLAIMS:
                s = next((x for x in seeds if x['vehicle'] == v and x['obstacle'] == name),
                         None)
                if s is None:
                    continue
                e = figures['vehicles'][v]['obstacles'].get(name, {})
                mu, _ = _lowest_any(e, modes)
                met = s['crossed'] and s['peak_torque_Nm'] <= s['claimed_peak_torque_Nm']
                lines.append(
                    f'  {v} {name}: at mu {s["friction"]} {s["outcome"]}, peak torque '
                    f'{s["peak_torque_Nm"]} N m (claimed <= {s["claimed_peak_torque_Nm"]});'
                    f' lowest friction crossing {"none" if mu is None else f"{mu:.3f}"}: '
                    f'{"reproduced" if met else "not reproduced"}')
                figures['seed_claims'].append({**s, 'reproduced': met, 'lowest': mu})
    for e in errors:
        lines.append(f'ERROR {e}')
    return '\n'.join(lines), figures
