"""rover_bench climb's bound: the contact-point model over the path, transients and joint
limits set aside; the previous one-contact bound beside it."""

import math

import pytest

from rover_control.model.description import load_rover
from rover_control.optimization.quasi_static import QuasiStaticModel, up_from_quaternion
from rover_control.tools.bench import climb

NAN = float('nan')


def test_modelled_needs_every_wheel_down_at_one_place_and_no_body_on_the_ground():
    assert climb.modelled([1.0, 1.0, 1.0, 1.0, 0.9999, 1.0], 0)
    assert not climb.modelled([1.0, 1.0, NAN, 1.0, 1.0, 1.0], 0)      # NaN: in the air
    assert not climb.modelled([1.0, 0.71, 1.0, 1.0, 1.0, 1.0], 0)     # floor and wall
    assert not climb.modelled([1.0] * 6, 1)                           # a link touches


def test_a_passive_joint_near_its_stop_is_at_a_limit():
    model = load_rover()
    upper = model.joints['left_bogie_joint'].upper
    assert climb.at_joint_limit({'left_bogie_joint': 0.0}, model) == []
    assert climb.at_joint_limit({'left_bogie_joint': upper - 0.01},
                                model) == ['left_bogie_joint']
    # steering joints have stops too, but servos hold them: not a passive reaction
    steer = model.joints['front_left_steering_joint'].upper
    assert climb.at_joint_limit({'front_left_steering_joint': steer}, model) == []


def _sample(slope_deg: float, single: bool, t: float, q=None) -> dict:
    """A path sample on a uniform slope: one contact per wheel where the model puts it."""
    model = load_rover()
    qs = QuasiStaticModel(model)
    half = math.radians(slope_deg) / 2
    q = q or {j: 0.0 for j in model.movable_joints}
    # REP 103: nose up on an upslope is a negative pitch about y
    quat = [0.0, -math.sin(half), 0.0, math.cos(half)]
    angles = [math.radians(slope_deg)] * 6
    fr = qs.contact_frames(q, angles, up_from_quaternion(quat))
    points = [{'link': w.link, 'wheel': i, 'point': fr.point[i].tolist(),
               'normal': fr.normal[i].tolist()} for i, w in enumerate(model.wheels)]
    return {'t': t, 'q': q, 'angles': angles, 'in_contact': [True] * 6, 'orientation': quat,
            'modelled': single, 'points': points, 'body_friction': 0.3}


def test_the_bound_is_the_path_maximum_without_transients_and_joint_limits():
    model = load_rover()
    at_stop = {j: 0.0 for j in model.movable_joints}
    at_stop['left_bogie_joint'] = model.joints['left_bogie_joint'].upper
    path = [_sample(0.0, True, 0.0), _sample(20.0, True, 1.0), _sample(25.0, False, 2.0),
            _sample(30.0, True, 3.0, q=at_stop), _sample(35.0, True, 4.0)]
    b = climb._bound(path, friction=0.55)
    # 35 deg needs tan(35) = 0.70 > 0.55, the friction the path was driven at: a transient
    assert (b['used'], b['transient'], b['at_limit']) == (3, 1, 1)
    assert b['bound'] == pytest.approx(math.tan(math.radians(25.0)), abs=3e-3)
    assert b['worst_t'] == 2.0
    assert b['with_transients'] == pytest.approx(math.tan(math.radians(35.0)), abs=3e-3)
    assert b['worst_links'] == sorted(w.link for w in model.wheels)
    # the one-contact bound uses only the samples that model describes (not the 25 deg one)
    one, used, aside = b['one_contact']
    assert (used, aside) == (4, 1)
    assert one == pytest.approx(math.tan(math.radians(35.0)), rel=0.02)


_END_TO_END = '''
import json
from rover_control.tools.bench import climb
from rover_control.model.description import DEFAULT_VEHICLE, load_rover
course = climb.obstacle_course('step_0.5D', load_rover(DEFAULT_VEHICLE))
res = climb._attempt(DEFAULT_VEHICLE, course, 'lq', True, 0.8, 0.1, 10.0, True)
path = res['path']
b = climb._bound(path, friction=0.8)
print(json.dumps({'crossed': res['crossed'], 'samples': len(path),
                  'with_points': sum(1 for s in path if s['points']),
                  'body_friction': sorted({s['body_friction'] for s in path if s['points']}),
                  'links': sorted({p['link'] for s in path if s['points'] for p in s['points']}),
                  'bound': b['bound'], 'transient': b['transient'], 'at_limit': b['at_limit'],
                  'one_contact': b['one_contact'][0]}))
'''


def test_a_crossing_of_the_6cm_step_gives_its_bound_from_the_plants_contact_points():
    """End to end, in-process (in a subprocess: the stack owns rclpy there): one crossing at
    friction 0.8 records the plant's contact points along the path, and the bound from them
    is the 6 cm step's (the bench finds the stack crossing from 0.639), below 0.8, and the
    optimiser's one-contact bound agrees with it (only wheels touch a 6 cm step)."""
    import json
    import os
    import subprocess
    import sys
    out = subprocess.run([sys.executable, '-c', _END_TO_END], capture_output=True, text=True,
                         timeout=300, env=os.environ)
    assert out.returncode == 0, out.stderr[-3000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r['crossed']
    assert r['with_points'] >= 0.95 * r['samples'] > 100
    assert r['body_friction'] == [pytest.approx(0.3)]
    assert r['links'] == sorted(w.link for w in load_rover().wheels)   # only wheels touch
    assert 0.58 < r['bound'] < 0.7
    # the middle wheels meeting the wall can lift the rear ones for an instant (nothing
    # holds that: a transient); one sample or two
    assert r['transient'] <= 2 and r['at_limit'] == 0
    assert r['one_contact'] == pytest.approx(r['bound'], abs=0.02)


def _stat(pid) -> list:
    """/proc/<pid>/stat's fields after the command name (state first, then the parent's PID),
    or [] when the process is gone."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()
    except OSError:
        return []


def _children(pid: int) -> list:
    """PIDs whose parent is ``pid`` (from /proc)."""
    import os
    return [int(e) for e in os.listdir('/proc')
            if e.isdigit() and (_stat(e) or [None, None])[1] == str(pid)]


def test_killing_the_climb_bench_leaves_no_worker_behind():
    """A SIGKILL to the bench (no clean-up runs in it) still ends its worker processes."""
    import os
    import signal
    import subprocess
    import sys
    import time
    proc = subprocess.Popen([sys.executable, '-m', 'rover_control.tools.bench', 'climb',
                             '--obstacles', 'step_0.5D', '--modes', 'speed_pi,lq_ff'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = []
    try:
        deadline = time.monotonic() + 60.0
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            workers = _children(proc.pid)
        assert len(workers) >= 2, 'the bench never started its two workers'
        proc.kill()
        proc.wait(timeout=10)
        deadline = time.monotonic() + 10.0
        alive = workers
        while alive and time.monotonic() < deadline:
            time.sleep(0.1)
            alive = [w for w in workers if _stat(w) and _stat(w)[0] != 'Z']
        assert not alive, f'workers {alive} outlived the bench'
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        for w in workers:      # only this test's own workers, by PID
            try:
                os.kill(w, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_the_obstacles_scale_with_the_wheel_diameter_and_start_ahead_of_the_front_wheels():
    """Steps and the 70 degree ramp are multiples of the vehicle's wheel diameter D, laid
    APPROACH_GAP ahead of its front wheels' rims: the six-wheel rover's courses are the ones
    its figures were measured on; the five-wheel rover's front wheels reach 0.43 m ahead."""
    from rover_sim.terrain import Terrain
    six, five = load_rover('rocker_bogie_6w'), load_rover('four_bar_fork_5w')
    assert climb.obstacle_course('step_1.5D', six) == 'flat:0.45,step:0.18,flat:1.0'
    assert climb.obstacle_course('slope_25', six) == 'flat:0.45,slope:25:1.0,flat:0.8'
    for model in (six, five):
        d = 2 * model.wheel_radius
        rim = max(model.wheel_centres()[:, 0]) + model.wheel_radius
        step = Terrain(climb.obstacle_course('step_2.0D', model))
        x0 = rim + climb.APPROACH_GAP
        assert step.height(x0 - 0.01) == 0.0
        assert step.height(x0 + 0.01) == pytest.approx(2 * d, abs=1e-3)
        ramp = Terrain(climb.obstacle_course('ramp70_2D', model))
        mid = x0 + 0.5 * 2 * d / math.tan(math.radians(70.0))
        assert math.degrees(ramp.profile_angle(mid)) == pytest.approx(70.0, abs=0.1)
        assert ramp.height(x0 + 0.2) == pytest.approx(2 * d, abs=1e-3)
        hills = Terrain(climb.obstacle_course('hills', model))
        assert hills.patches and hills.patches[0].x0 == pytest.approx(x0, abs=1e-3)


def _result(vehicle, obstacle, mode, lowest, torque=1.0, bound=None):
    crossed = lowest is not None
    r = {'vehicle': vehicle, 'obstacle': obstacle, 'mode': mode, 'crossable': crossed,
         'lowest': lowest, 'runs': [(1.6, 'crossed')], 'wall_s': 1.0, 'course': 'flat:1'}
    if crossed:
        r['at_lowest'] = {'peak_torque_Nm': torque, 'lateral_to_forward': 0.01}
        r['bound_from_path'] = bound
        r['bound_detail'] = {'worst_t_s': None}
    return r


def test_the_comparison_takes_each_vehicles_best_mode_and_says_which_did_not_cross():
    from types import SimpleNamespace
    args = SimpleNamespace(tolerance=0.02, speed=0.1)
    modes = list(climb.MODES)
    results = [_result('a', 'step_2.0D', 'speed_pi', 0.9, 2.0, 0.85),
               _result('a', 'step_2.0D', 'lq_ff', 0.8, 1.5, 0.78),
               _result('b', 'step_2.0D', 'speed_pi', None),
               _result('b', 'step_2.0D', 'lq_ff', None)]
    per = {v: climb._vehicle_table(v, ['step_2.0D'], modes, results, args)[1] for v in 'ab'}
    assert per['a']['obstacles']['step_2.0D']['bound'] == 0.78      # the least path bound
    assert per['a']['obstacles']['step_2.0D']['bound_valid']
    assert per['b']['obstacles']['step_2.0D']['lq_ff']['lowest'] is None
    lines, table = climb._comparison(['a', 'b'], ['step_2.0D'], modes, per)
    assert table['step_2.0D']['a'] == {'lowest': 0.8, 'mode': 'lq_ff', 'peak_torque_Nm': 1.5,
                                       'lateral_to_forward': 0.01, 'bound': 0.78}
    assert table['step_2.0D']['b'] == {'lowest': None}
    assert 'no cross' in lines[-1]


def test_the_end_state_says_what_held_the_rover():
    """A run that did not cross reports where it ended: the links other than wheels on the
    ground (high-centred), the wheels down and the passive joints at a stop."""
    model = load_rover()
    at_stop = {j: 0.0 for j in model.movable_joints}
    at_stop['left_bogie_joint'] = model.joints['left_bogie_joint'].upper
    sample = _sample(0.0, False, 3.0, q=at_stop)
    sample['points'] = sample['points'][:2] + [{'link': 'base_link', 'wheel': -1,
                                                'point': [0.0, 0.0, -0.2],
                                                'normal': [0.0, 0.0, 1.0]}]
    end = climb.end_state([_sample(0.0, True, 2.0), sample, {'points': None}], 0.8123)
    assert end == {'x_m': 0.812, 'links': ['base_link'],
                   'wheels': sorted(w.link for w in model.wheels[:2]),
                   'at_stop': ['left_bogie_joint']}
