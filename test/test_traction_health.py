"""The velocity filter's health checks and the traction controller's supervisor (pure: no
rclpy.init). The rover model of config/vehicles/rocker_bogie_6w.yaml, inputs made by hand at 100
Hz."""

import math

import numpy as np
import pytest

from rover_control.control.traction import (IDLE_RATE, ImuReading, SETTLE_TIME,
                                            straight_setpoints, supervise, TractionController,
                                            TractionParams)
from rover_control.estimation.body_velocity import BIAS_LIMIT, BodyVelocityEstimator
from rover_control.model.plausibility import PhysicalBounds

DT = 0.01
SPEED = 0.08


def imu(accel=(0.0, 0.0, 0.0)):
    return ImuReading(orientation=np.array([0.0, 0.0, 0.0, 1.0]), angular_velocity=np.zeros(3),
                      linear_acceleration=np.array(accel) + np.array([0.0, 0.0, 9.81]))


class Drive:
    """A rover on flat ground whose wheels roll without slip, fed to a TractionController
    tick by tick. With ``follow`` it obeys: braked, the plant holds the wheels and the rover
    stands from the next tick; driven, it speeds up towards ``speed`` at ACCEL; the IMU reads
    its acceleration plus whatever a test adds. Without, the wheels turn at ``omega``
    whatever the controller does (the IMU reads only what a test gives)."""

    ACCEL = 0.5      # m/s^2

    def __init__(self, model, speed=SPEED, follow=True, **params):
        self.ctl = TractionController(model, TractionParams(**params))
        self.joints = [w.joint for w in model.wheels]
        self.r = model.wheel_radius
        self.speed = speed
        self.v = speed                     # m/s, true, starting at speed
        self.a = 0.0                       # m/s^2, true, over the last period
        self.omega = np.full(6, speed / self.r)
        self.setpoints = straight_setpoints(model, speed)
        self.follow = follow
        self.t = 0.0

    def step(self, accel=(0.0, 0.0, 0.0), setpoints=None, hold=None):
        self.t += DT
        f = np.array(accel) + [self.a, 0.0, 0.0]
        out = self.ctl.step(self.t, {}, dict(zip(self.joints, self.omega)), imu(f),
                            self.setpoints if setpoints is None else setpoints, hold=hold)
        if self.follow:
            v = 0.0 if out.brake else min(self.v + self.ACCEL * DT, self.speed)
            self.a, self.v = (v - self.v) / DT, v
            self.omega = np.full(6, v / self.r)
        return out

    def run(self, seconds, **kw):
        return [self.step(**kw) for _ in range(int(round(seconds / DT)))]


@pytest.mark.parametrize('setpoints, settling, hold, kind', [
    (np.full(6, 1.0), False, None, ''),
    (np.zeros(6), False, None, 'idle'),
    (np.full(6, 0.5 * IDLE_RATE), False, None, 'idle'),
    (np.array([0, 0, 0, 0, 0, 2 * IDLE_RATE]), False, None, ''),
    (np.full(6, 1.0), False, 'imu rejected', 'input'),
    (np.full(6, 1.0), True, None, 'estimate'),
    (np.zeros(6), True, 'imu rejected', 'estimate'),      # the gravest reason is given
    (np.zeros(6), False, 'imu rejected', 'input'),
])
def test_supervisor_decisions(setpoints, settling, hold, kind):
    got, reason = supervise(setpoints, settling, hold, 'why')
    assert got == kind
    assert bool(reason) == bool(kind)


def test_an_acceleration_beyond_the_gate_is_not_integrated_but_widens_the_covariance():
    """Two filters in the same state: one gets a sample within the gate (integrated), the
    other a 50 m/s^2 one (beyond 23.6 m/s^2: not integrated); their covariances differ by
    exactly the velocity change the gated sample claimed, (|a| dt)^2 per axis."""
    ok, gated = BodyVelocityEstimator(accel_noise=0.01), BodyVelocityEstimator(accel_noise=0.01)
    for est in (ok, gated):
        est.reset(velocity=[0.08, 0.0, 0.0])
    assert not ok.predict(DT, np.eye(3), [1.0, 0.0, 9.81], accel_gate=23.6)
    assert gated.predict(DT, np.eye(3), [50.0, 0.0, 9.81], accel_gate=23.6)
    assert ok.velocity[0] == pytest.approx(0.09)                  # integrated
    assert gated.velocity[0] == pytest.approx(0.08)               # not integrated
    grown = np.diag(gated.P - ok.P)
    assert grown[:3] == pytest.approx([(50.0 * DT) ** 2] * 3, rel=1e-9)
    assert grown[3:] == pytest.approx([0.0] * 3, abs=1e-15)


@pytest.mark.parametrize('change, reason', [
    (lambda e: e.x.__setitem__(0, 4.0), 'speed'),
    (lambda e: e.x.__setitem__(3, 2 * BIAS_LIMIT), 'bias'),
    (lambda e: e.x.__setitem__(1, math.nan), 'not finite'),
    (lambda e: e.P.__setitem__((0, 0), -1.0), 'positive definite'),
])
def test_implausible_states_are_named(model, change, reason):
    est = BodyVelocityEstimator()
    speed = PhysicalBounds.from_rover(model).speed
    assert est.problem(speed) is None
    change(est)
    assert reason in est.problem(speed)


def test_idle_brakes_and_a_set_point_releases_at_once(model):
    drive = Drive(model)
    drive.setpoints = 1.05 * drive.setpoints      # a speed error: the integrators work
    out = drive.run(1.0)[-1]
    assert out.brake == '' and np.all(out.torque >= 0.0)
    assert drive.ctl.loop.integral.any()
    out = drive.step(setpoints=np.zeros(6))
    assert out.brake == 'idle' and not out.torque.any()
    assert not drive.ctl.loop.integral.any()               # nothing winds up against the brake
    out = drive.step()
    assert out.brake == '' and out.torque.any()


def test_start_up_brakes_until_the_estimate_has_settled(model):
    drive = Drive(model)
    first = drive.step()
    assert first.brake == 'estimate' and first.settling
    outs = drive.run(0.1)
    assert outs[-1].brake == '' and not outs[-1].settling
    assert sum(o.brake == 'estimate' for o in outs) <= 2


def test_a_hold_brakes_for_as_long_as_it_lasts(model):
    drive = Drive(model)
    drive.run(0.5)
    held = drive.run(0.2, hold='imu rejected (orientation not finite)')
    assert all(o.brake == 'input' and 'imu' in o.brake_reason for o in held)
    assert drive.step().brake == ''


def test_an_impact_sized_imu_sample_is_left_to_the_wheels(model):
    """One 50 m/s^2 sample while the wheels roll steadily: not integrated, its claim goes into
    the covariance, and the wheels, all trusted again, re-anchor the estimate in the same
    tick; it never leaves the truth. The controller brakes until they have agreed with it for
    SETTLE_TIME, then drives on."""
    drive = Drive(model)
    drive.run(1.0)
    outs = []
    for k in range(40):
        truth = drive.v                 # what the wheels said this tick
        outs.append(drive.step(accel=(50.0, 0.0, 0.0) if k == 0 else (0.0, 0.0, 0.0)))
        assert outs[-1].body_velocity[0] == pytest.approx(truth, abs=0.003), k
    assert drive.ctl.gated_samples == 1 and drive.ctl.resets == 0
    braked = [k for k, o in enumerate(outs) if o.brake]
    assert braked == list(range(len(braked)))                    # from the sample on
    assert SETTLE_TIME <= len(braked) * DT <= SETTLE_TIME + 0.02
    assert all(o.brake == 'estimate' and 'IMU' in o.brake_reason for o in outs[:len(braked)])


def test_a_wrong_but_plausible_acceleration_is_caught_by_the_wheels(model):
    """0.3 s of -15 m/s^2 more than the rover does (below the 23.6 m/s^2 gate: the IMU passes
    it off as motion) while it rolls at 0.08 m/s: the estimate runs backwards and the
    braking-slip limiter starts to pull the wheels after it. Within a few ticks the wheels'
    story (the same at every wheel, and not slip: they push no traction force that way)
    makes the estimate doubtful, and the controller brakes for the rest of the glitch (the
    held wheels keep the estimate; the bias the glitch then pushes into it is reset as
    implausible); once the IMU is sound again it drives up to speed and tracks the truth."""
    drive = Drive(model)
    drive.run(1.0)
    bad = drive.run(0.3, accel=(-15.0, 0.0, 0.0))
    assert min(o.body_velocity[0] for o in bad) < -0.2            # the estimate ran off
    first = next(k for k, o in enumerate(bad) if o.brake)
    assert first * DT <= 0.05, first
    assert all(o.brake == 'estimate' and not o.torque.any() for o in bad[first:])
    assert drive.ctl.resets >= 1
    outs = drive.run(1.0)
    driving = [k for k, o in enumerate(outs) if o.brake == '']
    assert driving and driving[0] * DT <= SETTLE_TIME + 0.05
    assert all(o.brake == '' for o in outs[driving[0]:])
    assert outs[-1].body_velocity[0] == pytest.approx(SPEED, abs=0.003) and drive.v == SPEED


def test_an_implausible_speed_is_reset_from_the_wheels(model):
    drive = Drive(model)
    drive.run(1.0)
    drive.ctl.estimator.x[0] = 5.0              # faster than anything the rover can do
    outs = []
    for _ in range(50):
        truth = drive.v
        outs.append(drive.step())
        # reset to zero with the start-up sigma and re-anchored by the wheels in the same tick
        assert outs[-1].body_velocity[0] == pytest.approx(truth, abs=0.003)
    assert drive.ctl.resets == 1 and 'speed' in drive.ctl.reset_reason
    assert outs[0].brake == 'estimate' and outs[-1].brake == ''
    drive.ctl.estimator.P[0, 0] = -1.0          # a broken covariance
    drive.step()
    assert drive.ctl.resets == 2 and 'positive definite' in drive.ctl.reset_reason


def test_genuine_all_wheel_slip_is_not_a_disagreement(model):
    """Stuck, every wheel pushed and spinning at 0.05 m/s rim speed: explained by traction,
    so the estimate keeps the IMU's zero and nothing is reset (the designed behaviour,
    test_traction.test_estimate_rides_the_imu_when_every_wheel_spins)."""
    drive = Drive(model, speed=0.0, follow=False, mode='speed_pi')
    drive.run(5.0)                              # at rest, idle: the filter learns the bias
    assert drive.ctl.resets == 0
    drive.setpoints = straight_setpoints(model, 0.05)
    r = model.wheel_radius
    for k in range(300):
        drive.omega = np.full(6, 0.05 / r * min((k + 1) / 20.0, 1.0))
        out = drive.step()
        assert np.all(out.torque > 0.0)
    assert drive.ctl.resets == 0 and out.brake == ''
    assert abs(out.body_velocity[0]) < 0.005 and np.all(out.slip > 0.9)
