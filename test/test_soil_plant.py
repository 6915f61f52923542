"""The plant on soil (rover_sim.soil): pybullet's external-force frames, a single-wheel rig
against the law, the whole rover on a soil slope, and the plant node's soil truth."""

import math

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient
import pytest
from sensor_msgs.msg import JointState

from rover_control.contact import ground_law
from rover_control.contact.soils import PRESETS
from rover_control.model.description import load_rover
from rover_sim.plant import GRAVITY, PlantConfig, PlantError, RoverPlant
from rover_sim.terrain import Terrain
from rover_sim.wheel_rig import WheelRig

pytestmark = pytest.mark.realtime     # nodes on the wall clock: one worker (pytest.ini)

MODEL = load_rover('rocker_bogie_6w')
LOAD = MODEL.total_mass * GRAVITY / len(MODEL.wheels)

_TWO_LINKS = '''<?xml version="1.0"?>
<robot name="two"><link name="base"><inertial><origin xyz="0.05 -0.02 0.01" rpy="0.3 0 0.2"/>
<mass value="2"/><inertia ixx="0.02" iyy="0.03" izz="0.04" ixy="0" ixz="0" iyz="0"/>
</inertial></link><link name="arm"><inertial><origin xyz="0.1 0.02 0" rpy="0 0.4 0"/>
<mass value="1"/><inertia ixx="0.01" iyy="0.02" izz="0.015" ixy="0" ixz="0" iyz="0"/>
</inertial></link><joint name="j" type="fixed"><parent link="base"/><child link="arm"/>
<origin xyz="0.2 0 0" rpy="0 0 0.5"/></joint></robot>'''


def test_world_frame_force_and_torque_on_a_link_are_world_coordinates(tmp_path):
    """rover_sim.soil relies on applyExternalForce(link, F, p, WORLD_FRAME) taking F and p in
    world coordinates and applyExternalTorque(link, tau, WORLD_FRAME) world axes, for a child
    link: checked by the momentum and angular momentum they add in one step (no gravity)."""
    path = tmp_path / 'two.urdf'
    path.write_text(_TWO_LINKS)
    c = BulletClient(connection_mode=pb.DIRECT)
    try:
        c.setGravity(0, 0, 0)
        body = c.loadURDF(str(path), basePosition=[1.0, 2.0, 3.0],
                          baseOrientation=c.getQuaternionFromEuler([0.2, -0.1, 0.7]),
                          flags=pb.URDF_USE_INERTIA_FROM_FILE)
        c.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0)
        dt = 1.0 / 240.0
        c.setPhysicsEngineParameter(fixedTimeStep=dt)
        mass = 3.0     # base 2 kg + arm 1 kg
        com = ((np.array(c.getBasePositionAndOrientation(body)[0]) * 2.0
                + np.array(c.getLinkState(body, 0)[0])) / mass)
        force = np.array([3e-3, -2e-3, 5e-3])
        point = np.array([1.3, 2.1, 2.9])
        torque = np.array([1e-4, 2e-4, -1e-4])
        c.applyExternalForce(body, 0, force.tolist(), point.tolist(), pb.WORLD_FRAME)
        c.applyExternalTorque(body, 0, torque.tolist(), pb.WORLD_FRAME)
        c.stepSimulation()
        v_base, w = (np.array(x) for x in c.getBaseVelocity(body))
        v_arm = np.array(c.getLinkState(body, 0, computeLinkVelocity=1)[6])
        momentum = 2.0 * v_base + 1.0 * v_arm
        assert momentum == pytest.approx(force * dt, rel=1e-3)           # dP = F dt
        # dL about the common centre of mass = ((p - com) x F + tau) dt; L = I_world w
        inertia = np.zeros((3, 3))
        for link, m in ((-1, 2.0), (0, 1.0)):
            if link < 0:
                pos, quat = c.getBasePositionAndOrientation(body)
                local = np.diag(c.getDynamicsInfo(body, -1)[2])
            else:
                pos, quat = c.getLinkState(body, 0)[:2]
                local = np.diag(c.getDynamicsInfo(body, 0)[2])
            rot = np.array(c.getMatrixFromQuaternion(quat)).reshape(3, 3)
            d = np.array(pos) - com
            inertia += rot @ local @ rot.T + m * (d @ d * np.eye(3) - np.outer(d, d))
        expected = (np.cross(point - com, force) + torque) * dt
        assert inertia @ w == pytest.approx(expected, rel=2e-3, abs=1e-12)
    finally:
        c.disconnect()


@pytest.mark.parametrize('ground', sorted(PRESETS))
def test_single_wheel_rig_matches_the_law(ground):
    """One driven wheel towed at a commanded slip under a set load: the towing motor's force
    (the drawbar pull), the wheel motor's torque and the sinkage within 5% of the law's
    (0.5% of the load, or of load x radius, for a pull or torque near zero)."""
    with WheelRig(ground, load=LOAD) as rig:
        for slip in (-0.4, 0.0, 0.2, 0.5, 0.8):
            point = rig.run(slip, seconds=2.0)
            law = rig.law.exact(LOAD, slip)
            assert point.measured_slip == pytest.approx(slip, abs=2e-3)
            assert point.load == pytest.approx(LOAD, rel=1e-3)
            assert abs(point.pull - float(law.pull)) <= max(0.05 * abs(float(law.pull)),
                                                            0.005 * LOAD)
            assert abs(point.torque - float(law.torque)) <= max(
                0.05 * abs(float(law.torque)), 0.005 * LOAD * MODEL.wheel_radius)
            assert point.sinkage == pytest.approx(float(law.sinkage), rel=0.05)


@pytest.fixture(scope='module')
def slope_run():
    """The rover driving up a 3 degree LETE-sand slope at constant wheel torque, for 4 s."""
    deg = 3.0
    config = PlantConfig(ground='lete_sand', start_x=1.0)
    plant = RoverPlant(MODEL, Terrain(f'slope:{deg}:30'), config)
    try:
        rows = []
        for k in range(400):
            plant.command_torques(np.full(6, 0.9))
            plant.advance(0.01)
            if k >= 250:
                rows.append((plant.soil_truth(), plant.contacts(), plant.base_state(),
                             plant.joint_state(noisy=False)))
        yield deg, rows, plant
    finally:
        plant.close()


def test_on_a_soil_slope_the_loads_carry_the_weight_and_the_pulls_the_grade(slope_run):
    deg, rows, _ = slope_run
    a = math.radians(deg)
    weight = MODEL.total_mass * GRAVITY
    speeds = [np.linalg.norm(base.linear_velocity) for _, _, base, _ in rows]
    assert speeds[-1] > 0.05 and abs(speeds[-1] - speeds[0]) < 0.05 * speeds[-1]  # steady
    load = np.mean([soil.load.sum() for soil, _, _, _ in rows])
    pull = np.mean([soil.pull.sum() for soil, _, _, _ in rows])
    assert load == pytest.approx(weight * math.cos(a), rel=0.01)
    assert pull == pytest.approx(weight * math.sin(a), rel=0.05)
    normal = np.mean([c.normal_force.sum() for _, c, _, _ in rows])
    assert normal == pytest.approx(load, rel=1e-6)        # the truth topics agree
    traction = np.mean([c.traction_force.sum() for _, c, _, _ in rows])
    assert traction == pytest.approx(pull, rel=1e-6)


def test_soil_truth_slip_is_the_wheels_true_slip(slope_run):
    """Independently of rover_sim.soil: each wheel's absolute spin (joint rate plus the body's
    rotation about the axle) against the body's speed along the slope, straight driving."""
    _, rows, _ = slope_run
    r = MODEL.wheel_radius
    wheel_index = [MODEL.movable_joints.index(w.joint) for w in MODEL.wheels]
    for soil, _, base, joints in rows[-20:]:
        axle = base.rotation @ np.array([0.0, 1.0, 0.0])
        rim = r * (joints.velocity[wheel_index] + base.angular_velocity @ axle)
        v = np.linalg.norm(base.linear_velocity)
        assert soil.slip == pytest.approx((rim - v) / rim, abs=0.01)
    mean_slip = np.mean([s.slip for s, _, _, _ in rows], axis=0)
    assert np.all((mean_slip > 0.36) & (mean_slip < 1.0))   # driving uphill: past level's


def test_soil_forces_fade_out_at_rest_and_friction_cannot_be_set():
    plant = RoverPlant(MODEL, Terrain('flat:5'), PlantConfig(ground='lete_sand',
                                                             settle_time=1.0))
    try:
        plant.hold()
        plant.advance(1.0)
        base = plant.base_state()
        assert np.linalg.norm(base.linear_velocity) < 1e-3          # parked, not pushed
        assert plant.contacts().normal_force.sum() == pytest.approx(
            MODEL.total_mass * GRAVITY, rel=0.01)
        sink = plant.soil_truth().sinkage
        law = ground_law('lete_sand', MODEL.wheel_radius, MODEL.wheel_width, LOAD)
        assert np.all(np.abs(sink - float(law.exact(LOAD, 0.0).sinkage)) < 1e-3)
        with pytest.raises(PlantError, match='soil law'):
            plant.set_friction(0.5)
    finally:
        plant.close()


def test_plant_node_on_soil_publishes_the_soil_truth(processes, ros, params_dir):
    processes.start_node('plant', params_files=[params_dir / 'plant.yaml'],
                         params={'ground': 'lete_sand'})
    rec = {t: ros.record(t, JointState) for t in ('ground_truth/slip',
                                                  'ground_truth/sinkage')}
    assert ros.wait_for(lambda: all(len(r) for r in rec.values()), 60.0), processes.logs()
    first = rec['ground_truth/sinkage'].last.header.stamp.sec
    assert ros.wait_for(lambda: rec['ground_truth/sinkage'].last.header.stamp.sec >= first + 2,
                        60.0)                         # 2 s of sim time on: at rest
    wheels = list(MODEL.wheel_names)
    slip, sink = rec['ground_truth/slip'].last, rec['ground_truth/sinkage'].last
    assert list(slip.name) == wheels and list(sink.name) == wheels
    assert sum(sink.effort) == pytest.approx(MODEL.total_mass * GRAVITY, rel=0.03)   # N
    assert all(0.0005 < z < 0.01 for z in sink.position)                             # m
    res = ros.set_parameters('plant', friction=0.3)['friction']
    assert not res.successful and 'soil law' in res.reason


def test_a_rigid_feature_on_a_soil_ground_keeps_coulomb_contact():
    """ground lete_sand, the course's middle rigid: a rover standing on the rigid part feels
    no soil, and pybullet's friction holds it on a rigid 10 degree slope (soil alone would
    not: its peak traction ratio is below tan 10 deg)."""
    plant = RoverPlant(MODEL, Terrain('flat:0.5,slope:10:3@rigid'),
                       PlantConfig(ground='lete_sand', start_x=1.5, settle_time=1.0))
    try:
        assert set(plant.soils) == {'lete_sand'} and plant.has_rigid_ground
        x0 = plant.base_state().position[0]
        plant.hold()
        plant.advance(1.0)
        assert not np.any(plant.soil_truth().in_contact)
        assert abs(plant.base_state().position[0] - x0) < 2e-3
        assert plant.contacts().traction_force.sum() == pytest.approx(
            MODEL.total_mass * GRAVITY * math.sin(math.radians(10.0)), rel=0.05)
        plant.set_friction(0.5)                    # acts on the rigid part
    finally:
        plant.close()


def test_the_traction_controllers_velocity_filter_holds_on_soil():
    """On LETE sand every wheel slips about 0.36 on the level: the filter takes each wheel's
    rolling row as r w (1 - S) with S the slip its torque makes there (the law), and keeps
    every wheel's no-penetration row, so its speed estimate stays on the truth with no contact
    angles given (docs/design.md, "The velocity filter on soil")."""
    from rover_control.tools.bench.soil import scenario
    from rover_control.tools.bench.traction import run_scenario
    course = scenario('slope', 1.0, 'lete_sand')
    for mode, ff in (('lq', 'torque_optimizer'), ('speed_pi', None)):
        r = run_scenario(MODEL, course, mode, 0.8, max_time=12.0, feedforward=ff,
                         ground='lete_sand', contact_angles='none')
        assert r['velocity_error_mps'] < 0.003            # true speed about 0.035 m/s
        assert 0.3 < r['mean_abs_slip'] < 0.5
