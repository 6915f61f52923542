"""The pybullet plant on its own (no ROS): contact truth, differential, actuation, determinism."""

import math

import numpy as np
import pytest

from rover_control.model.spatial import euler_from_quaternion
from rover_sim.plant import GRAVITY, PlantConfig, PlantError, RoverPlant
from rover_sim.terrain import Terrain

QUIET = dict(gyro_noise=0.0, gyro_bias=0.0, accel_noise=0.0, accel_bias=0.0,
             orientation_noise=0.0, joint_position_noise=0.0, joint_velocity_noise=0.0)


def make(model, course='flat:30', **kw):
    return RoverPlant(model, Terrain(course), PlantConfig(**{**QUIET, **kw}))


def test_settles_on_flat_ground_with_the_weight_on_six_wheels(model):
    with make(model) as plant:
        plant.advance(1.0)
        c = plant.contacts()
        weight = model.total_mass * GRAVITY
        assert c.in_contact.all()
        assert c.normal_force.sum() == pytest.approx(weight, rel=0.02)
        # plausible share per wheel: the rocker-bogie spreads the load, none carries double
        assert np.all(c.normal_force > 0.5 * weight / 6)
        assert np.all(c.normal_force < 2.0 * weight / 6)
        assert np.allclose(c.angle, 0.0, atol=math.radians(0.1))
        assert c.body_contacts == 0


def test_no_temporary_urdf_outlives_loading(model, tmp_path, monkeypatch):
    """The URDF goes through a temporary file only while pybullet loads it (also on reset), so a
    plant killed mid-run leaves nothing in the temporary directory."""
    import tempfile
    monkeypatch.setattr(tempfile, 'tempdir', str(tmp_path))
    plant = make(model)
    try:
        assert plant.body >= 0 and list(tmp_path.iterdir()) == []
        plant.reset()
        plant.advance(0.1)
        assert plant.contacts().in_contact.all()
        assert list(tmp_path.iterdir()) == []
    finally:
        plant.close()


def test_normal_coherence_tells_one_contact_from_two(model):
    """A wheel on the floor touches at one place (coherence 1); pushed against a wall taller
    than its radius it touches the floor and the wall (normals 90 deg apart: about 0.71),
    and its averaged contact angle (about 45 deg) describes neither."""
    with make(model, 'flat:0.3,step:0.18,flat:1', start_x=-0.03) as plant:
        plant.advance(0.5)
        assert plant.contacts().normal_coherence == pytest.approx([1.0] * 6, abs=1e-6)
        plant.command_torques([0.4] * 6)
        plant.advance(1.0)
        c = plant.contacts()
        front = [model.wheel_names.index(n) for n in ('front_left', 'front_right')]
        others = [k for k in range(6) if k not in front]
        assert c.in_contact.all()
        assert np.all(np.abs(c.normal_coherence[front] - math.sqrt(0.5)) < 0.05)
        assert np.all(c.normal_coherence[others] > 0.9999)
        assert np.all(np.abs(np.degrees(c.angle[front]) - 45.0) < 10.0)


def test_contact_angles_equal_a_20_degree_slope(model):
    with make(model, 'slope:20:6', start_x=3.0) as plant:
        plant.advance(1.0)
        c = plant.contacts()
        assert c.in_contact.all()
        assert np.degrees(c.angle) == pytest.approx([20.0] * 6, abs=0.5)
        # on a slope the ground carries the weight's normal component
        weight = model.total_mass * GRAVITY
        assert c.normal_force.sum() == pytest.approx(weight * math.cos(math.radians(20)),
                                                     rel=0.02)
        # the body pitches nose up: REP 103 pitch is negative
        pitch = euler_from_quaternion(plant.base_state().orientation)[1]
        assert math.degrees(pitch) == pytest.approx(-20.0, abs=0.5)


def test_hold_keeps_the_rover_still_on_a_slope(model):
    with make(model, 'slope:20:6', start_x=3.0) as plant:
        plant.hold()
        x0 = plant.base_state().position.copy()
        plant.advance(2.0)
        assert np.linalg.norm(plant.base_state().position - x0) < 0.002
        assert plant.holding


def test_differential_keeps_body_pitch_at_the_mean_rocker_angle(model):
    with make(model, 'hills:4:0.08:1.0:1:10', start_x=1.0, start_yaw=0.3) as plant:
        plant.command_torques([0.4] * 6)
        worst, moved = 0.0, 0.0
        for _ in range(200):
            plant.advance(0.01)
            body, rockers = plant.pitch_plane_angles()
            worst = max(worst, abs(body - rockers.mean()))
            q = plant.joint_positions()
            moved = max(moved, abs(q['left_rocker_joint']))
            assert q['left_rocker_joint'] == pytest.approx(-q['right_rocker_joint'], abs=1e-3)
        assert math.degrees(moved) > 2.0      # the terrain really worked the differential
        assert math.degrees(worst) < 0.5


def test_equal_torques_drive_it_straight(model):
    with make(model) as plant:
        plant.command_torques([0.3] * 6)
        while plant.base_state().position[0] < 2.0 and plant.time < 20.0:
            plant.advance(0.05)
        state = plant.base_state()
        assert state.position[0] >= 2.0
        assert abs(state.position[1]) < 0.01
        assert abs(math.degrees(euler_from_quaternion(state.orientation)[2])) < 0.5
        js = plant.joint_state(noisy=False)
        rates = [js.velocity[js.names.index(w.joint)] for w in model.wheels]
        assert np.all(np.array(rates) > 0)      # positive wheel rate rolls forward


def test_torque_beyond_the_limit_is_clamped_and_reported(model):
    with make(model) as plant:
        limit = model.wheel_torque_limit
        report = plant.command_torques([0.0, 2 * limit, -2 * limit, 1.0, 0.0, 0.0])
        assert report.applied.tolist() == [0.0, limit, -limit, 1.0, 0.0, 0.0]
        assert report.clamped.tolist() == [False, True, True, False, False, False]
        with pytest.raises(PlantError):
            plant.command_torques([0.0] * 5)
        with pytest.raises(PlantError):
            plant.command_torques([0.0, 0.0, math.nan, 0.0, 0.0, 0.0])


def test_steering_follows_its_rate_limit_and_joint_limits(model):
    with make(model) as plant:
        report = plant.command_steering([0.6, -0.6, 5.0, 0.0])
        assert report.clamped.tolist() == [False, False, True, False]
        plant.advance(0.2)
        q = plant.joint_positions()
        step = model.steering_rate_limit * 0.2
        assert abs(q['front_left_steering_joint']) <= step + 0.02
        plant.advance(2.0)
        q = plant.joint_positions()
        assert q['front_left_steering_joint'] == pytest.approx(0.6, abs=0.02)
        assert q['rear_left_steering_joint'] == pytest.approx(-0.6, abs=0.02)
        upper = model.joints['front_right_steering_joint'].upper
        assert q['front_right_steering_joint'] == pytest.approx(upper, abs=0.02)


def test_imu_at_rest_reads_gravity_in_the_body_frame(model):
    with make(model, 'slope:20:6', start_x=3.0) as plant:
        plant.hold()
        plant.advance(0.5)
        imu = plant.imu()
        a = math.radians(20)
        # nose up by 20 deg: gravity's reaction tilts toward +x in the body frame
        assert imu.linear_acceleration == pytest.approx(
            [GRAVITY * math.sin(a), 0.0, GRAVITY * math.cos(a)], abs=0.05)
        assert np.linalg.norm(imu.angular_velocity) < 1e-3


def test_same_seed_same_run_other_seed_other_noise(model):
    def run(seed):
        plant = RoverPlant(model, Terrain('rough:3:0.04:0.3:1'), PlantConfig(seed=seed))
        plant.command_torques([0.5, 0.4, 0.5, 0.5, 0.4, 0.5])
        plant.command_steering([0.1, -0.1, 0.1, -0.1])
        log = []
        for _ in range(100):
            plant.advance(0.01)
            js, imu = plant.joint_state(), plant.imu()
            log.append(np.concatenate([js.position, js.velocity, imu.linear_acceleration,
                                       plant.base_state().position]))
        plant.close()
        return np.array(log)

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_bad_settings_are_refused_with_a_reason(model):
    with pytest.raises(PlantError, match='time_step'):
        PlantConfig(time_step=0.5).validated()
    with pytest.raises(PlantError, match='friction'):
        PlantConfig(friction=-0.1).validated()
    with pytest.raises(PlantError, match='gyro_noise'):
        PlantConfig(gyro_noise=math.nan).validated()


def test_before_step_runs_before_every_physics_step_and_its_commands_act_at_once(model):
    """``advance(..., before_step)`` (the real-time plant node's 'arrival' timing): the hook
    sees each step's start time, and a torque it sets drives from that step on."""
    with make(model) as plant:
        starts = []

        def hook():
            starts.append(plant.time)
            if len(starts) == 3:          # a command arriving before the period's third step
                plant.command_torques([1.0] * 6)
        dt = plant.config.time_step
        assert plant.advance(4 * dt, before_step=hook) == 4
        assert starts == pytest.approx([0.0, dt, 2 * dt, 3 * dt], abs=1e-12)
        late = plant.joint_state(noisy=False)
    with make(model) as plant:   # the same command from the period's start: more wheel speed
        plant.command_torques([1.0] * 6)
        plant.advance(4 * dt)
        early = plant.joint_state(noisy=False)
    idx = [list(late.names).index(w.joint) for w in model.wheels]
    assert np.all(late.velocity[idx] > 0.0)
    assert np.all(early.velocity[idx] > 1.5 * late.velocity[idx])   # 4 steps of torque vs 2


@pytest.mark.parametrize('vehicle', ['articulated_4w', 'four_bar_fork_5w'])
def test_base_link_is_the_urdf_frame_when_the_base_inertia_is_not_diagonal(vehicle):
    """pybullet's base frame is the base's principal inertial frame; for a body whose shapes
    are off-centre in x and z (products of inertia) it is turned from base_link (1.0 deg in
    pitch for the articulated vehicle). The plant reports base_link: every link frame seen
    from it is where the model puts it, and the body stands level on flat ground."""
    import pybullet as pb
    from rover_control.model.description import load_rover
    model = load_rover(vehicle)
    assert abs(model.links[model.root].inertial.inertia[0, 2]) > 1e-4     # the case at hand
    with make(model) as plant:
        plant.hold()
        plant.advance(1.0)
        base = plant.base_state()
        poses = model.link_poses(plant.joint_positions())
        for name, joint in model.joints.items():
            state = pb.getLinkState(plant.body, plant._index[name], computeForwardKinematics=1,
                                    physicsClientId=plant._cid)
            seen = base.rotation.T @ (np.array(state[4]) - base.position)
            assert seen == pytest.approx(poses[joint.child][:3, 3], abs=5e-4), joint.child
        roll, pitch, _ = euler_from_quaternion(base.orientation)
        centres_z = model.wheel_centres(plant.joint_positions())[:, 2]
        if np.ptp(centres_z) < 1e-3:          # wheel centres level in the body: body level
            assert abs(pitch) < math.radians(0.1) and abs(roll) < math.radians(0.1)
