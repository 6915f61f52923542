"""Traction control, pure parts: slip ratio, LQ design, wheel loop, velocity estimate."""

from dataclasses import replace
import math

import numpy as np
import pytest

from rover_control.contact import contact_law
from rover_control.control.kinematics import RoverKinematics
from rover_control.control.traction import (augmented_system, body_projection,
                                            GainSchedule, ImuReading,
                                            lq_gains, lq_gains_closed_form, quaternion_matrix,
                                            RIGID_SLIP_SETPOINT,
                                            slip_linearisation, slip_ratio, straight_setpoints,
                                            TractionController, TractionError, TractionParams,
                                            WheelGeometry, WheelLoop, WheelSlipModel)
from rover_control.estimation.body_velocity import BodyVelocityEstimator

DT = 0.01   # s, the plant's control period


@pytest.fixture(scope='module')
def wheel(model):
    return WheelSlipModel.from_rover(model)


# -- slip ratio ------------------------------------------------------------------------------

@pytest.mark.parametrize('rim, ground, expected', [
    (0.10, 0.05, 0.5),        # driving: (r w - v) / (r w)
    (0.05, 0.10, -0.5),       # braking: (r w - v) / v
    (0.08, 0.08, 0.0),        # rolling
    (0.10, 0.0, 1.0),         # spinning in place
    (0.0, 0.10, -1.0),        # locked wheel, sliding
    (-0.10, -0.05, 0.5),      # reverse, driving: same sign as forward
    (-0.05, -0.10, -0.5),     # reverse, braking
    (0.10, -0.05, 1.0),       # spinning forward while sliding back: clipped at 1
])
def test_slip_ratio_driving_and_braking_definitions(rim, ground, expected):
    assert slip_ratio(rim, ground, 0.01) == pytest.approx(expected, abs=1e-12)


def test_slip_ratio_guard_near_zero_speed():
    # both speeds below the floor: the floor is the denominator, so noise stays small
    assert slip_ratio(0.001, -0.001, 0.02) == pytest.approx(0.1)
    assert slip_ratio(0.0, 0.0, 0.02) == 0.0
    s = slip_ratio(np.linspace(-1e-3, 1e-3, 101), np.zeros(101), 0.02)
    assert np.all(np.isfinite(s)) and np.max(np.abs(s)) <= 0.05 + 1e-12
    with pytest.raises(TractionError):
        slip_ratio(0.1, float('nan'))
    with pytest.raises(TractionError):
        slip_ratio(0.1, 0.1, speed_floor=0.0)


# -- slip dynamics and LQ design ---------------------------------------------------------------

def test_linearisation_matches_a_finite_difference_of_the_slip_dynamics(wheel):
    """eq. (22) against dS/dt of the single-wheel model with a smooth friction law, at an
    equilibrium at steady speed (F_load = F_t)."""
    r, j, m, fz = wheel.radius, wheel.inertia, wheel.mass, wheel.normal_force
    mu_max, s0 = 0.8, 0.15

    def mu(s):
        return mu_max * (1.0 - math.exp(-abs(s) / s0)) * math.copysign(1.0, s)

    def mu_slope(s):
        return mu_max / s0 * math.exp(-abs(s) / s0)

    v = 0.05
    for s_eq in (0.2, -0.2):
        f_eq = fz * mu(s_eq)
        tau_eq = r * f_eq     # steady speed: the wheel's traction balances the load

        def sdot(s, tau):
            f = fz * mu(s)
            if s >= 0:   # driving
                return ((1 - s) ** 2 * r * tau / j - (1 - s) * ((1 - s) * r * r / j + 1 / m) * f
                        + (1 - s) * f_eq / m) / v
            return (r * tau / j - (r * r / j + (1 + s) / m) * f + (1 + s) * f_eq / m) / v

        assert sdot(s_eq, tau_eq) == pytest.approx(0.0, abs=1e-9)
        a, b = slip_linearisation(v, s_eq, wheel, contact_law('coulomb', slope=mu_slope(s_eq)))
        h = 1e-6
        assert a == pytest.approx((sdot(s_eq + h, tau_eq) - sdot(s_eq - h, tau_eq)) / (2 * h),
                                  rel=1e-5)
        assert b == pytest.approx((sdot(s_eq, tau_eq + h) - sdot(s_eq, tau_eq - h)) / (2 * h),
                                  rel=1e-5)
    # Coulomb sliding: no slope, a pure integrator of the torque excess
    a, b = slip_linearisation(v, 0.2, wheel)
    assert a == 0.0 and b == pytest.approx(0.64 * r / (j * v))


@pytest.mark.parametrize('a, b, q1, q2, r', [
    (0.0, 1100.0, 1e-5, 0.04, 1.0),
    (-50.0, 300.0, 1.0, 10.0, 0.1),
    (20.0, 5.0, 0.0, 1.0, 2.0),        # unstable open loop (past the friction peak)
    (0.0, -40.0, 3.0, 0.5, 0.01),      # negative input gain
    (-4000.0, 2.0e4, 1e-3, 1e-2, 10.0),
])
def test_riccati_gains_equal_the_2x2_closed_form(a, b, q1, q2, r):
    k, p = lq_gains(a, b, q1, q2, r)
    k_cf, p_cf = lq_gains_closed_form(a, b, q1, q2, r)
    assert np.allclose(p, p_cf, rtol=1e-8, atol=1e-14)
    assert np.allclose(k, k_cf, rtol=1e-8, atol=1e-14)
    # the paper's integral gain, K2 = sqrt(Q22 / R) (times sign(b))
    assert k[1] == pytest.approx(math.copysign(math.sqrt(q2 / r), b), rel=1e-9)
    A, B = augmented_system(a, b)
    residual = A.T @ p + p @ A - p @ B @ B.T @ p / r + np.diag([q1, q2])
    assert np.max(np.abs(residual)) < 1e-8 * max(1.0, np.max(np.abs(p)))
    assert np.all(np.linalg.eigvalsh(p) > 0)
    assert np.all(np.linalg.eigvals(A - B @ k.reshape(1, 2)).real < 0)


def test_gain_schedule_closed_form_equals_scipy_care_at_every_speed(wheel):
    for params in (TractionParams(), TractionParams(friction_slope=2.0, q_slip=1.0)):
        fast = GainSchedule(params, wheel)
        care = GainSchedule(params, wheel, solver='care')
        assert np.allclose(fast.table, care.table, rtol=1e-7, atol=1e-12)


def test_scalar_gain_lookup_is_the_interpolation_of_the_table(wheel):
    """gains_at (the wheel loop's per-wheel lookup) gives np.interp's numbers exactly: at and
    between the grid speeds, below and beyond it, either sign."""
    sched = GainSchedule(TractionParams(), wheel)
    grid = sched.speeds
    speeds = np.concatenate([grid, np.sqrt(grid[1:] * grid[:-1]), [0.0, grid[0] / 2,
                                                                   grid[-1] * 3]])
    speeds = np.concatenate([speeds, -speeds])
    columns = sched.gain_columns(speeds)
    for k, v in enumerate(speeds):
        assert sched.gains_at(float(v)) == tuple(float(c[k]) for c in columns)


def test_wheel_loop_slip_is_the_slip_ratio(wheel):
    """The loop's per-wheel slip is slip_ratio of its rim and ground speeds (with the floor
    widened by twice the speed uncertainty), driving, braking and reversing."""
    rng = np.random.default_rng(3)
    loop = WheelLoop(6, TractionParams(), wheel)
    r = wheel.radius
    for _ in range(200):
        w = rng.uniform(-8.0, 8.0, 6)
        v = rng.uniform(-0.6, 0.6, 6)
        sigma = rng.uniform(0.0, 0.02)
        out = loop.step(0.01, np.zeros(6), w, v, speed_uncertainty=sigma)
        floor = TractionParams().speed_floor + 2.0 * sigma
        assert np.array_equal(out.slip, slip_ratio(r * w, v, floor))


def test_bad_weights_are_refused():
    with pytest.raises(TractionError):
        lq_gains(0.0, 100.0, 1.0, 0.0, 1.0)
    with pytest.raises(TractionError):
        lq_gains(0.0, 0.0, 1.0, 1.0, 1.0)
    with pytest.raises(TractionError):
        TractionParams(slip_setpoint=1.5).validated()
    with pytest.raises(TractionError):
        TractionParams(mode='fuzzy').validated()


def _sampled_loop(schedule, v, braking=False, dt=DT):
    """Spectral radius of the slip loop as the controller runs it: the linearised plant held
    over each period (zero-order hold), the integrator stepped by Euler, u = -K x."""
    p = schedule.params
    slip = -p.brake_slip_setpoint if braking else p.slip_setpoint
    a, b = slip_linearisation(max(v, p.speed_floor), slip, schedule.wheel,
                              schedule.law)
    k = schedule.gains(v)[0, 2:] if braking else schedule.gains(v)[0, :2]
    ad = math.exp(a * dt)
    bd = b * dt if a == 0.0 else b * (ad - 1.0) / a
    m = np.array([[ad - bd * k[0], -bd * k[1]], [dt, 1.0]])
    return np.max(np.abs(np.linalg.eigvals(m)))


def test_speed_schedule_keeps_the_coulomb_slip_loop_poles_and_is_stable_at_100_hz(wheel):
    schedule = GainSchedule(TractionParams(), wheel)
    ref = np.sort_complex(np.linalg.eigvals(schedule.closed_loop_matrix(0.055)))
    for v in (0.02, 0.1, 0.5, 1.0):
        poles = np.sort_complex(np.linalg.eigvals(schedule.closed_loop_matrix(v)))
        assert np.allclose(poles, ref, rtol=1e-6)   # Q(v) = Q (v/v_ref)^2 with a = 0
    for v in np.geomspace(0.005, 2.0, 30):          # beyond the grid too (clamped)
        for braking in (False, True):
            assert np.all(np.linalg.eigvals(schedule.closed_loop_matrix(v, braking)).real < 0)
            assert _sampled_loop(schedule, v, braking) < 0.99
    # gains grow with speed (b ~ 1/v): K1 and K2 proportional to v on a Coulomb contact
    g = schedule.gains([0.05, 0.1])
    assert g[1, 1] / g[0, 1] == pytest.approx(2.0, rel=0.05)
    assert g[1, 0] / g[0, 0] == pytest.approx(2.0, rel=0.05)


# -- the wheel loop ------------------------------------------------------------------------------

def _linearised_run(wheel, params, mu, a_true=0.0, v=0.05, seconds=4.0):
    """The linearised slip model (22) about (S*, tau*) with tau* = r mu N, which the controller
    does not know, and a friction-slope term a_true it does not assume either, closed by the
    wheel loop in lq mode. The wheel starts gripping (S = 0 is a floor: below tau* it sticks);
    the speed set-point (rim speed 2 v) asks for more than the grip allows, so once the wheel
    breaks away the driving-slip limiter is the loop in charge."""
    loop = WheelLoop(1, params, wheel)
    s_star = loop.schedule.slip_setpoint
    _, b = slip_linearisation(v, s_star, wheel)
    tau_star = wheel.radius * mu * wheel.normal_force
    s = 0.0
    history = []
    for _ in range(int(seconds / DT)):
        omega = v / (wheel.radius * (1.0 - s))
        out = loop.step(DT, [2.0 * v / wheel.radius], [omega], [v])
        tau = out.torque[0]
        s += DT * (a_true * (s - s_star) + b * (tau - tau_star))
        s = min(max(s, 0.0), 0.95)
        history.append((s, tau, out.limited[0]))
    return np.array(history), tau_star


class CoulombWheel:
    """One wheel on a Coulomb contact (pybullet's law) at a steady ground speed v: it sticks
    (r omega = v) while |tau| <= r mu N and otherwise slides with J domega/dt = tau - r mu N."""

    def __init__(self, wheel, mu, v):
        self.w, self.mu, self.v = wheel, mu, v
        self.omega = v / wheel.radius

    def advance(self, tau, dt, substeps=20):
        r, j = self.w.radius, self.w.inertia
        limit = r * self.mu * self.w.normal_force
        for _ in range(substeps):
            rel = r * self.omega - self.v
            if abs(rel) < 1e-9 and abs(tau) <= limit:
                self.omega = self.v / r
                continue
            direction = math.copysign(1.0, rel if abs(rel) >= 1e-9 else tau)
            new = self.omega + dt / substeps * (tau - direction * limit) / j
            if (r * new - self.v) * rel < 0.0:   # crossed the ground speed: it grips again
                new = self.v / r
            self.omega = new
        return float(slip_ratio(r * self.omega, self.v, 0.02))


@pytest.mark.parametrize('mu', [0.3, 0.6, 1.0])
@pytest.mark.parametrize('a_true', [0.0, -50.0])
def test_linearised_slip_converges_to_the_setpoint_with_zero_steady_error(wheel, mu, a_true):
    params = TractionParams(mode='lq')
    hist, tau_star = _linearised_run(wheel, params, mu, a_true=a_true)
    s, tau, limited = hist[:, 0], hist[:, 1], hist[:, 2]
    assert np.all(limited[-200:] == 1)                   # the slip limiter holds the wheel
    assert s[-1] == pytest.approx(RIGID_SLIP_SETPOINT, abs=1e-5)
    assert np.max(np.abs(s[-50:] - RIGID_SLIP_SETPOINT)) < 1e-4
    assert tau[-1] == pytest.approx(tau_star, rel=1e-4)  # r mu N found without knowing mu
    assert np.all(s < 0.6)


@pytest.mark.parametrize('mu', [0.3, 0.8])
def test_coulomb_wheel_is_held_at_the_slip_setpoint_while_speed_pi_spins_it(wheel, mu):
    """The same loop on the contact law it will meet in pybullet: the wheel grips, the speed
    PI raises the torque until it breaks away, then the limiter holds S at S* by keeping the
    torque at r mu N; the baseline lets the wheel spin up toward its set-point."""
    v = 0.05
    results = {}
    for mode in ('lq', 'speed_pi'):
        loop = WheelLoop(1, TractionParams(mode=mode), wheel)
        contact = CoulombWheel(wheel, mu, v)
        slips, taus = [], []
        for _ in range(500):
            out = loop.step(DT, [0.3 / wheel.radius], [contact.omega], [v])
            slips.append(contact.advance(out.torque[0], DT))
            taus.append(out.torque[0])
        results[mode] = (np.array(slips), np.array(taus))
    s_lq, tau_lq = results['lq']
    s_pi, _ = results['speed_pi']
    tau_star = wheel.radius * mu * wheel.normal_force
    assert np.mean(s_lq[-200:]) == pytest.approx(0.2, abs=0.01)
    assert np.max(np.abs(s_lq[-200:] - 0.2)) < 0.03
    assert np.mean(tau_lq[-200:]) == pytest.approx(tau_star, rel=0.01)
    assert s_pi[-1] > 0.8          # 0.3 m/s rim speed at 0.05 m/s ground speed


def test_speed_pi_tracks_the_setpoint_and_feedforward_adds_torque(wheel):
    params = TractionParams(mode='speed_pi')
    loop = WheelLoop(2, params, wheel)
    out = loop.step(DT, [1.0, 1.0], [1.0, 1.0], [0.06, 0.06], feedforward=[0.0, 0.5])
    assert out.torque == pytest.approx([0.0, 0.5])
    out = loop.step(DT, [1.0, 1.0], [0.5, 0.5], [0.03, 0.03])
    assert out.torque[0] == pytest.approx(params.speed_kp * 0.5 + loop.integral[0] -
                                          DT * params.speed_ki * 0.5, rel=1e-9)


def test_anti_windup_when_the_motor_saturates(wheel):
    """A stalled wheel saturates the motor for 5 s; the moment its error reverses, the torque
    leaves the limit (no wound-up integrator to unwind)."""
    params = TractionParams(mode='speed_pi', torque_limit=0.5)
    loop = WheelLoop(1, params, wheel)
    for _ in range(500):
        out = loop.step(DT, [2.0], [0.0], [0.0])
    assert out.torque[0] == 0.5 and out.saturated[0]
    tt = params.tracking_time
    # integrator held within the tracking band above the limit
    assert loop.integral[0] <= 0.5 + params.speed_ki * 2.0 * tt + 1e-9
    # now the wheel overspeeds: torque must come off the limit within two ticks
    out1 = loop.step(DT, [2.0], [2.5], [0.15])
    out2 = loop.step(DT, [2.0], [2.5], [0.15])
    assert out2.torque[0] < 0.5 - 0.01 and out1.torque[0] <= 0.5


def _spin_down(wheel, tracking_time):
    """A wheel in the air (no friction) spinning at 5x its ground-speed estimate, with a motor
    limit of 0.05 N m: the driving-slip limiter wants a large braking torque, the motor
    saturates for ~0.3 s, then the slip reaches its set-point."""
    v = 0.05
    params = TractionParams(mode='lq', torque_limit=0.05, tracking_time=tracking_time)
    loop = WheelLoop(1, params, wheel)
    contact = CoulombWheel(wheel, 0.0, v)
    contact.omega = 5.0 * v / wheel.radius
    slips, saturated = [], []
    for _ in range(300):
        out = loop.step(DT, [2.0 * v / wheel.radius], [contact.omega], [v])
        slips.append(contact.advance(out.torque[0], DT))
        saturated.append(out.saturated[0] and out.limited[0] == 1)
    slips = np.array(slips)
    first = int(np.argmax(slips <= loop.schedule.slip_setpoint))
    return slips, first, np.array(saturated)


def test_slip_limiter_anti_windup_when_the_motor_saturates(wheel):
    """Back-calculation keeps the limiter's integral at what the motor can do, so when the
    saturated wheel reaches S* the torque returns at once: a small dip, never braking slip.
    Without it (tracking time 10 s) the wound-up integral drives the wheel into braking."""
    slips, first, saturated = _spin_down(wheel, TractionParams().tracking_time)
    assert saturated[:first].sum() >= 10          # it really was limited and saturated
    assert np.min(slips[first:]) > 0.05
    assert slips[-1] == pytest.approx(0.2, abs=1e-3)
    slips_nt, first_nt, _ = _spin_down(wheel, 10.0)
    assert np.min(slips_nt[first_nt:]) < 0.0     # braking slip from the wound-up integral


# -- contact geometry and velocity estimate ------------------------------------------------------

def test_ground_speeds_on_flat_ground_and_a_pitching_bogie(model):
    geo = WheelGeometry(model)
    rows = geo.rows({}, {}, np.eye(3))
    assert np.allclose(rows.tangent, [1.0, 0.0, 0.0])
    assert np.allclose(rows.ground_speeds([0.05, 0.0, 0.0], [0, 0, 0]), 0.05)
    # yaw rate: left wheels (y > 0) slower, right faster by w * y
    g = rows.ground_speeds([0.0, 0.0, 0.0], [0.0, 0.0, 0.1])
    y = model.wheel_centres()[:, 1]
    assert np.allclose(g, -0.1 * y)
    # the left bogie turning nose up about its pivot lifts the front wheel, sinks the middle
    rate = {'left_bogie_joint': -0.2}
    rows = geo.rows({}, rate, np.eye(3), contact_angles=[math.pi / 2] + [0.0] * 5)
    frames = model.joint_frames()
    pivot = frames['left_bogie_joint'][0]
    lever = rows.point[0] - pivot
    expected = (-0.2 * np.cross([0.0, 1.0, 0.0], lever)) @ rows.tangent[0]
    assert rows.tangent[0] == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)  # a wall: tangent up
    assert rows.ground_speeds(np.zeros(3), np.zeros(3))[0] == pytest.approx(expected)
    assert expected > 0


def test_ground_speeds_are_the_kinematics_modules(model):
    """One definition: the slip's ground speed equals kinematics.wheel_ground_speeds for a
    tilted, articulated, moving rover with some contact angles unknown."""
    rng = np.random.default_rng(3)
    kin = RoverKinematics(model)
    geo = WheelGeometry(model)
    for _ in range(5):
        q = {j: rng.uniform(-0.3, 0.3) for j in model.movable_joints}
        qdot = {j: rng.uniform(-0.5, 0.5) for j in model.movable_joints}
        twist = rng.uniform(-0.2, 0.2, 6)
        rho = rng.uniform(-0.6, 0.6, 6)
        rho[[1, 4]] = np.nan
        rot = quaternion_matrix(rng.normal(size=4))
        expected = kin.wheel_ground_speeds(q, twist, contact_angles=rho, attitude=rot,
                                           qdot=qdot)
        rows = geo.rows(q, qdot, rot, rho)
        assert rows.ground_speeds(twist[:3], twist[3:]) == pytest.approx(expected, abs=1e-12)
        assert rows.known.tolist() == [True, False, True, True, False, True]


def _imu_still(v_dot=(0.0, 0.0, 0.0)):
    return ImuReading(orientation=np.array([0.0, 0.0, 0.0, 1.0]), angular_velocity=np.zeros(3),
                      linear_acceleration=np.array(v_dot) + np.array([0.0, 0.0, 9.81]))


def test_estimate_ignores_a_spinning_wheel(model):
    """Rover at 0.05 m/s on flat ground; the front-left wheel, driven toward three times the
    others' speed, spins at twice its rim speed. The estimate stays at 0.05 (IMU + five good
    wheels), the spinning wheel is not trusted and reads slip 0.5."""
    ctl = TractionController(model, TractionParams(mode='speed_pi'))
    ctl.estimator.reset(velocity=[0.05, 0.0, 0.0])
    r = model.wheel_radius
    joints = [w.joint for w in model.wheels]
    setpoints = np.full(6, 0.05 / r)
    for k in range(300):
        omega = np.full(6, 0.05 / r)
        if k >= 50:
            omega[0] = 0.10 / r
            setpoints[0] = 0.15 / r
        vel = dict(zip(joints, omega))
        out = ctl.step(k * DT, {}, vel, _imu_still(), setpoints)
    assert out.body_velocity[0] == pytest.approx(0.05, abs=5e-4)
    assert not out.trusted[0] and out.trusted[1:].all()
    assert out.slip[0] == pytest.approx(0.5, abs=0.01)
    assert np.allclose(out.slip[1:], 0.0, atol=0.01)


def test_estimate_rides_the_imu_when_every_wheel_spins(model):
    """Rover at rest for 5 s (the filter learns the bias), then stuck (true speed 0) with all
    six wheels spun up to 0.05 m/s rim speed: the filter keeps the IMU's zero, so the slip
    reads ~1, not 0. The IMU carries it until its own uncertainty covers the wheels' story
    (several seconds at this noise level)."""
    ctl = TractionController(model, TractionParams(mode='speed_pi'))
    r = model.wheel_radius
    joints = [w.joint for w in model.wheels]
    for k in range(500):
        ctl.step(k * DT, {}, dict(zip(joints, np.zeros(6))), _imu_still(), np.zeros(6))
    for k in range(500, 800):
        # the wheels spin up under the controller's torque (over 0.2 s, as the rotor inertia
        # allows), the rover does not move
        omega = np.full(6, 0.05 / r * min((k - 499) / 20.0, 1.0))
        out = ctl.step(k * DT, {}, dict(zip(joints, omega)), _imu_still(),
                       np.full(6, 0.05 / r))
        if k >= 505:     # the first few ticks' slip is within the wheels' noise
            assert not out.trusted.any()
        assert np.all(out.torque > 0.0)       # driving: this slip has the traction's sign
    assert abs(out.body_velocity[0]) < 0.005       # a tenth of the rim speed
    assert np.all(out.slip > 0.9)
    assert out.velocity_sigma < 0.01


def test_estimator_learns_the_accelerometer_bias_while_the_wheels_agree():
    est = BodyVelocityEstimator(accel_noise=0.01, bias_walk=1e-5)
    bias = np.array([0.02, 0.0, -0.01])
    rot = np.eye(3)
    for _ in range(2000):
        est.predict(DT, rot, bias + [0.0, 0.0, 9.81])
        est.update(np.eye(3)[[0, 2]], [0.0, 0.0], [1e-6, 1e-6])
    assert est.bias[0] == pytest.approx(0.02, abs=2e-3)
    assert est.bias[2] == pytest.approx(-0.01, abs=2e-3)


def test_controller_refuses_non_finite_input_and_never_outputs_nan(model):
    ctl = TractionController(model)
    joints = [w.joint for w in model.wheels]
    vel = dict(zip(joints, np.zeros(6)))
    with pytest.raises(TractionError):
        ctl.step(0.0, {}, vel, _imu_still(), [float('nan')] * 6)
    with pytest.raises(TractionError):
        ctl.step(0.0, {}, {**vel, joints[2]: float('inf')}, _imu_still(), np.zeros(6))
    with pytest.raises(TractionError):
        ctl.step(0.0, {}, {}, _imu_still(), np.zeros(6))
    bad_imu = _imu_still()
    bad_imu.orientation = np.zeros(4)
    with pytest.raises(TractionError):
        ctl.step(0.0, {}, vel, bad_imu, np.zeros(6))
    out = ctl.step(0.0, {}, vel, _imu_still(), np.full(6, 1.0))
    assert np.all(np.isfinite(out.torque)) and np.all(np.abs(out.torque) <= 3.0)


def test_configure_redesigns_the_gains_at_once(model):
    ctl = TractionController(model)
    before = ctl.loop.schedule.gains(0.05)[0, 1]
    ctl.configure(TractionParams(q_integral=4 * TractionParams().q_integral))
    assert ctl.loop.schedule.gains(0.05)[0, 1] == pytest.approx(2.0 * before)


def _reference_update(x, P, H, y, var, gate, sides):
    """Sequential gated scalar Kalman updates on the full 6-state, Joseph form, as textbooks
    write them (the estimator computes the same in the 3-d subspace its rows live in)."""
    x, P = x.copy(), P.copy()
    order = np.argsort(np.abs(y - H @ x[:3]))
    accepted = np.zeros(len(y), dtype=bool)
    for k in order:
        h = np.concatenate([H[k], np.zeros(3)])
        s = h @ P @ h + var[k]
        nu = y[k] - h @ x
        if nu * nu > gate * s and sides[k] * nu >= 0.0:
            continue
        gain = P @ h / s
        x = x + gain * nu
        ikh = np.eye(6) - np.outer(gain, h)
        P = ikh @ P @ ikh.T + var[k] * np.outer(gain, gain)
        accepted[k] = True
    return x, P, accepted


def test_estimator_update_equals_the_textbook_sequential_joseph_update():
    rng = np.random.default_rng(11)
    for trial in range(20):
        est = BodyVelocityEstimator()
        a = rng.normal(size=(6, 6))
        est.P = a @ a.T * 1e-3 + np.eye(6) * 1e-5
        est.x = rng.normal(size=6) * 0.05
        m = 14
        H = rng.normal(size=(m, 3))
        y = H @ est.x[:3] + rng.normal(size=m) * 0.03
        y[rng.integers(0, m, 3)] += 0.5                  # outliers the gate must refuse
        var = rng.uniform(1e-6, 1e-3, m)
        sides = rng.choice([-1.0, 0.0, 1.0], m)
        x_ref, P_ref, acc_ref = _reference_update(est.x, est.P, H, y, var, 9.0, sides)
        acc = est.update(H, y, var, 9.0, sides)
        assert acc.tolist() == acc_ref.tolist()
        assert 0 < acc.sum() < m
        assert est.x == pytest.approx(x_ref, abs=1e-12)
        assert np.allclose(est.P, P_ref, rtol=1e-9, atol=1e-15)


def test_wheel_geometry_frames_are_the_models(model):
    rng = np.random.default_rng(5)
    geo = WheelGeometry(model)
    for _ in range(5):
        q = {j: rng.uniform(-0.5, 0.5) for j in model.movable_joints}
        ours = geo.frames(q)
        for name, (origin, axis) in model.joint_frames(q).items():
            assert ours[name][0] == pytest.approx(origin, abs=1e-12)
            assert ours[name][1] == pytest.approx(axis, abs=1e-12)


# -- integral action in body space (no integrator fight) -----------------------------------------

def _body_map(model):
    """G = (forward, yaw) of the level rover with the steering straight, wheel rates per unit
    body speed and yaw rate (r times): (t_x, t_y c_x - t_x c_y) per wheel."""
    rows = WheelGeometry(model).rows({}, {}, np.eye(3))
    t, c = rows.tangent, rows.point
    return np.stack([t[:, 0], t[:, 1] * c[:, 0] - t[:, 0] * c[:, 1]], axis=1)


def test_body_projection_keeps_the_body_wrench_and_shares_it_by_load(model):
    G = _body_map(model)                     # two motions: the projection is general in k
    rng = np.random.default_rng(2)
    load = rng.uniform(10.0, 30.0, 6)
    for _ in range(5):
        tau = rng.normal(size=6)
        out = body_projection(G, load, tau)
        assert G.T @ out == pytest.approx(G.T @ tau, abs=1e-12)          # same f = G' tau
        assert body_projection(G, load, out) == pytest.approx(out, abs=1e-12)   # a projection
        # the least sum tau_i^2 / w_i with that wrench: tau = W G lambda
        lam, *_ = np.linalg.lstsq(load[:, None] * G, out, rcond=None)
        assert out == pytest.approx((load[:, None] * G) @ lam, abs=1e-12)
    # along one motion (straight ahead, what the controller uses) a drive is shared in
    # proportion to load, whatever the torques that made it
    g = G[:, :1]
    out = body_projection(g, load, rng.normal(size=6) + 0.5)
    assert out / load == pytest.approx(np.full(6, out[0] / load[0]), rel=1e-9)
    assert body_projection(g, load, np.full(6, 0.5)) == pytest.approx(3.0 * load / load.sum())
    # push-pull between the front and rear wheels, or left against right with the steering
    # straight (yaw, held by the side friction), drives nothing: it is projected out
    fight = np.array([-0.3, 0.1, 0.2, -0.3, 0.1, 0.2])
    assert G.T @ fight == pytest.approx([0.0, 0.0], abs=1e-12)
    assert body_projection(G, None, fight) == pytest.approx(np.zeros(6), abs=1e-12)
    yaw = np.array([-0.1, -0.1, -0.1, 0.1, 0.1, 0.1])
    assert body_projection(g, None, yaw + fight) == pytest.approx(np.zeros(6), abs=1e-12)
    # every loaded wheel on one side: yaw and force cannot be told apart, pseudo-inverse
    one_side = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    out = body_projection(G, one_side, np.full(6, 0.5))
    assert out[3:] == pytest.approx(np.zeros(3)) and np.all(np.isfinite(out))


def test_push_pull_integral_leaks_while_the_body_demand_keeps_its_integral(model, wheel):
    """Six rigidly coupled wheels at their set-point (no speed error): a wound-up push-pull
    integral decays as exp(-t / integral_leak_time) and the body demand (here 0.2 N m on every
    wheel, e.g. rolling resistance) stays; a common speed error still integrates without
    decay."""
    params = TractionParams(mode='speed_pi', integral_leak_time=0.5)
    loop = WheelLoop(6, params, wheel)
    G = _body_map(model)[:, :1]
    fight = np.array([-0.3, 0.1, 0.2, -0.3, 0.1, 0.2])
    loop._i_common[:] = 0.2
    loop._i_wheel[:] = fight
    w = np.full(6, 1.0)
    for _ in range(100):                                  # 1 s, no speed error
        out = loop.step(DT, w, w, np.full(6, 0.06), body_map=G)
    common, push_pull = loop.integral_parts
    assert common == pytest.approx(np.full(6, 0.2), abs=1e-12)
    assert push_pull == pytest.approx(fight * math.exp(-1.0 / 0.5), rel=1e-9)
    assert out.torque == pytest.approx(0.2 + fight * math.exp(-0.99 / 0.5), rel=1e-9)
    for _ in range(100):                                  # 1 s, every wheel 0.1 rad/s slow
        loop.step(DT, w, w - 0.1, np.full(6, 0.06), body_map=G)
    common, _ = loop.integral_parts
    assert common == pytest.approx(np.full(6, 0.2 + 0.1 * params.speed_ki * 1.0), abs=1e-9)


@pytest.mark.parametrize('mode, leak', [('speed_pi', None), ('lq', None), ('speed_pi', 1e6)])
def test_no_integrator_fight_after_a_step_in_the_plant(model, mode, leak):
    """The rover drives over a 5 cm step onto flat ground at a constant 0.15 m/s. With the
    push-pull part of the speed integral leaking (default integral_leak_time), 3 to 4 s after
    the rear wheels' climb the wheels' mean torques agree to 0.05 N m, the speed is held and
    almost no power goes into the wheels. Without the leak (1e6 s: the old six independent
    integrators, same increments) the wheels keep pushing against each other (front about
    -0.25 N m, middle and rear +0.13 N m on each side) at constant speed."""
    from rover_sim.plant import PlantConfig, RoverPlant
    from rover_sim.terrain import Terrain
    speed = 0.15
    plant = RoverPlant(model, Terrain('flat:1,step:0.05,flat:3'),
                       PlantConfig(friction=0.8, seed=4, start_x=0.62))
    params = TractionParams(mode=mode)
    if leak is not None:
        params = replace(params, integral_leak_time=leak)
    ctl = TractionController(model, params)
    setpoints = straight_setpoints(model, speed)
    climbed = None
    late = []
    try:
        while plant.time < 12.0 and len(late) < 100:
            js = plant.joint_state()
            imu = plant.imu()
            out = ctl.step(plant.time, dict(zip(js.names, js.position)),
                           dict(zip(js.names, js.velocity)),
                           ImuReading(imu.orientation, imu.angular_velocity,
                                      imu.linear_acceleration), setpoints)
            plant.command_torques(out.torque)
            plant.advance(DT)
            if climbed is None and np.all(plant.contacts().point[[2, 5], 2] > 0.045):
                climbed = plant.time                          # both rear wheels on top
            if climbed is not None and plant.time > climbed + 3.0:
                truth = plant.joint_state(noisy=False)
                omega = truth.velocity[[truth.names.index(j) for j in ctl.wheel_joints]]
                late.append((out.torque, plant.base_state().linear_velocity[0],
                             float(np.abs(out.torque) @ np.abs(omega))))
    finally:
        plant.close()
    assert climbed is not None and len(late) == 100, 'the rover did not climb the step'
    mean = np.mean([x[0] for x in late], axis=0)
    spread = float(np.ptp(mean))
    power = float(np.mean([x[2] for x in late]))
    print(f'{mode}, leak {leak or params.integral_leak_time} s: rear wheels up at {climbed:.2f} '
          f's; 3-4 s later mean torques {np.round(mean, 3)} N m (spread {spread:.3f}), '
          f'sum |tau omega| {power:.3f} W')
    assert np.mean([x[1] for x in late]) == pytest.approx(speed, abs=0.01)
    if leak is None:
        assert spread < 0.05
        assert power < 0.2
    else:
        assert spread > 0.2
        assert power > 0.5


def test_on_soil_the_set_point_and_linearisation_come_from_the_ground_law(wheel):
    """ground = a soil preset, slip_setpoint 0: S* is the law's slip of peak tractive
    efficiency and the LQ design takes mu'(S*) from the law (a < 0: the soil's rising pull
    stabilises the slip); an operator's slip_setpoint overrides S*."""
    from rover_control.contact import ground_law
    law = ground_law('lete_sand', wheel.radius, wheel.width, wheel.normal_force)
    schedule = GainSchedule(TractionParams(ground='lete_sand'), wheel)
    assert schedule.law is law
    assert schedule.slip_setpoint == pytest.approx(law.efficient_slip())
    v = 0.05
    a, b = slip_linearisation(v, schedule.slip_setpoint, wheel, schedule.law)
    assert a < 0.0 and a == pytest.approx(
        -((1 - schedule.slip_setpoint) ** 2 * wheel.radius ** 2 / wheel.inertia
          + (1 - schedule.slip_setpoint) / wheel.mass) * wheel.normal_force
        * law.slope(schedule.slip_setpoint) / v)
    rigid = GainSchedule(TractionParams(), wheel)
    assert rigid.slip_setpoint == RIGID_SLIP_SETPOINT and rigid.law.name == 'coulomb'
    assert not np.allclose(schedule.table, rigid.table)
    assert GainSchedule(TractionParams(ground='lete_sand', slip_setpoint=0.3),
                        wheel).slip_setpoint == 0.3
    with pytest.raises(TractionError, match='slip_setpoint'):
        TractionParams(slip_setpoint=0.01).validated()


def test_on_soil_the_model_slip_is_taken_in_the_direction_of_travel(model):
    """A wheel pushing backwards while rolling backwards drives (S > 0), as one pushing
    forwards while rolling forwards: the slip its torque makes on the soil has one sign."""
    from rover_control.contact import ground_law
    ctl = TractionController(model, TractionParams(ground='lete_sand'))
    wheel = ctl.wheel_model
    law = ground_law('lete_sand', wheel.radius, wheel.width, wheel.normal_force)
    torque = 0.2 * wheel.normal_force * wheel.radius
    expected = float(law.expected_slip(0.2))
    assert 0.3 < expected < 0.6
    for sign in (1.0, -1.0):
        ctl.loop.traction_torque[:] = sign * torque
        s = ctl._model_slip(np.full(ctl.n, sign * 0.05), None)
        assert s == pytest.approx(np.full(ctl.n, expected))
    rigid = TractionController(model, TractionParams())
    assert np.all(rigid._model_slip(np.full(rigid.n, 0.05), None) == 0.0)
