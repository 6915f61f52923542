"""ROS glue shared by every node: declared parameters, diagnostics, input watchdogs, main().

Nodes stay thin: they turn messages into numpy arrays, call a pure module, and publish. What
they have in common lives here:

* ``ParamSet``: declares a node's ``Param`` list (``rover_control.model.settings``: one
  declaration per parameter, in the pure module whose settings it is, or in the node): a
  description, a unit and a range (FloatingPointRange / IntegerRange), read-only where
  structural; a string parameter with choices lists them in the descriptor's
  ``additional_constraints`` (``descriptor``). rclpy checks
  ranges and read-only before any callback; ``ParamSet`` adds one-of checks for strings and an
  optional cross-parameter ``validate`` hook, both refusing with a reason so the old value
  stays. An integer where a double is declared (``ros2 param set /node gain 1``, ``gain: 1`` in
  a params file) is taken as that double. ``ParamSet.values`` is the snapshot a node reads
  once per tick; ``version`` counts accepted changes (a node re-designs gains when it moves).
* ``Diagnostics``: one DiagnosticStatus per node on ``diagnostics``, with key/values, counters
  of rejected input, published at 1 Hz (steady clock) and at once when the level changes,
  stamped on the node's clock (sim time when driven by the plant).
* ``run(node_class)``: the demo_nodes_py main(): init, spin (``executor.LeanExecutor``), clean
  shutdown on Ctrl-C; a node that declares ``REALTIME_PRIORITY`` and sets it above 0 (opt-in:
  0 by default) gets its threads under SCHED_FIFO first (``set_realtime_priority``).
"""

from __future__ import annotations

from dataclasses import replace
import math
import os
import sys
from types import SimpleNamespace
from typing import Callable, Iterable, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from rover_control.model.settings import Param
from rover_control.ros.executor import LeanExecutor
from rover_control.ros.wheel_msgs import observed_contact_angles, WheelArrayError

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE


def descriptor(p: Param) -> ParameterDescriptor:
    """The ROS ParameterDescriptor of a Param: description with its unit, read-only flag,
    FloatingPointRange / IntegerRange, choices (or the range) in additional_constraints."""
    text = p.description
    if p.unit:
        text += f' [{p.unit}]'
    d = ParameterDescriptor(name=p.name, description=text, read_only=p.read_only)
    if p.choices:   # checked by ParamSet (rclpy has no field for them)
        d.additional_constraints = 'one of: ' + ', '.join(map(str, p.choices))
    if p.lo is not None or p.hi is not None:
        lo = p.lo if p.lo is not None else -sys.float_info.max
        hi = p.hi if p.hi is not None else sys.float_info.max
        if isinstance(p.default, bool):
            pass
        elif isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
            d.additional_constraints = f'{int(lo)} <= value <= {int(hi)}'
        elif isinstance(p.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
            d.additional_constraints = f'{lo:g} <= value <= {hi:g}'
    return d


class ParamSet:
    """Declares ``specs`` on ``node`` and keeps a snapshot of their values.

    Args:
        node: the rclpy node.
        specs: the Param list.
        validate: optional cross-parameter check ``validate(values) -> reason or None`` called
            with the would-be snapshot (a SimpleNamespace) before a change is accepted.
        ranges: optional ``ranges(read_only_values) -> {name: (lo, hi)}``: ranges that depend
            on the read-only parameters (a limit of the vehicle file ``vehicle`` names). The
            read-only parameters are declared first, then the others with these ranges, so a
            start-up value is checked against the node's own vehicle.
    Raises:
        ValueError at construction when a start-up value breaks a choice or ``validate``.

    Users type integers: an INTEGER value for a parameter declared DOUBLE, from a params file,
    ``-p name:=1`` or the SetParameters service (``ros2 param set``), is taken as the double
    (a pre-set callback converts it before rclpy checks the type and the range).
    """

    def __init__(self, node: Node, specs: Iterable[Param],
                 validate: Optional[Callable[[SimpleNamespace], Optional[str]]] = None,
                 ranges: Optional[Callable[[dict], dict]] = None):
        self._node = node
        self.specs = {p.name: p for p in specs}
        self._validate = validate
        # rclpy declares a parameter with its start-up override as given, so an integer for a
        # double would be refused at declaration: convert those overrides first (rclpy keeps
        # them in Node._parameter_overrides and has no public way to change one)
        overrides = getattr(node, '_parameter_overrides', {})
        for p in self.specs.values():
            given = overrides.get(p.name)
            if p.is_double and given is not None and given.type_ == Parameter.Type.INTEGER:
                overrides[p.name] = Parameter(p.name, Parameter.Type.DOUBLE, float(given.value))
        first = [p for p in self.specs.values() if p.read_only]
        for p in first:
            node.declare_parameter(p.name, p.default, descriptor(p))
        if ranges is not None:
            for name, (lo, hi) in ranges({p.name: node.get_parameter(p.name).value
                                          for p in first}).items():
                self.specs[name] = replace(self.specs[name], lo=lo, hi=hi)
        for p in self.specs.values():
            if not p.read_only:
                node.declare_parameter(p.name, p.default, descriptor(p))
        values = {n: node.get_parameter(n).value for n in self.specs}
        reason = self._check(values)
        if reason:
            raise ValueError(f'{node.get_name()}: bad parameters: {reason}')
        self.values = SimpleNamespace(**values)
        self.version = 0
        node.add_pre_set_parameters_callback(self._integers_as_doubles)
        node.add_on_set_parameters_callback(self._on_set)

    def _integers_as_doubles(self, params) -> list:
        """Pre-set callback: an INTEGER value for a DOUBLE parameter becomes that double."""
        out = []
        for p in params:
            spec = self.specs.get(p.name)
            if spec is not None and spec.is_double and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            out.append(p)
        return out

    def _check(self, values: dict) -> Optional[str]:
        for name, value in values.items():
            spec = self.specs[name]
            if spec.choices and value not in spec.choices:
                return f'{name}={value!r} not one of {list(spec.choices)}'
            if isinstance(value, float) and not math.isfinite(value):
                return f'{name} must be finite'
        if self._validate is not None:
            return self._validate(SimpleNamespace(**values))
        return None

    def _on_set(self, params) -> SetParametersResult:
        proposed = dict(vars(self.values))
        for p in params:
            if p.name in self.specs:
                proposed[p.name] = p.value
        reason = self._check(proposed)
        if reason:
            self._node.get_logger().warning(f'parameter change refused: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        self.values = SimpleNamespace(**proposed)
        self.version += 1
        return SetParametersResult(successful=True)


class Diagnostics:
    """The node's health on ``diagnostics`` (diagnostic_msgs/DiagnosticArray).

    ``update(level, message, **values)`` sets the current status; ``reject(kind, reason)``
    counts a rejected input, logs it (throttled) and keeps the last reason; both publish at once
    when the level changes, otherwise ``publish()`` runs every ``period`` s of the steady clock
    (so a node still reports when the clock stops, e.g. the plant it runs on died).
    ``refresh``, if given, returns values (a dict) that are costly to compute every control
    period; they are computed only when a status is published.

    Stamps: ``stamp()``, if given (the plant: its own sim time), else the node's clock, which
    is sim time with ``use_sim_time`` (every shipped params file sets it): every stamp a node
    writes is on the plant's clock.
    """

    def __init__(self, node: Node, hardware_id: str = 'rover', period: float = 1.0,
                 refresh=None, stamp=None):
        self._node = node
        self._refresh = refresh
        self._stamp = stamp
        self._pub = node.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.name = f'{node.get_name()}'
        self.hardware_id = hardware_id
        self.level = OK
        self.message = 'starting'
        self.values: dict = {}
        self.rejected: dict = {}
        self.last_rejection = ''
        self._timer = node.create_timer(period, self.publish,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def update(self, level: int, message: str, **values):
        changed = level != self.level
        self.level, self.message = level, message
        self.values.update({k: v for k, v in values.items()})
        if changed:
            self.publish()

    def reject(self, kind: str, reason: str):
        self.rejected[kind] = self.rejected.get(kind, 0) + 1
        self.last_rejection = f'{kind}: {reason}'
        self._node.get_logger().warning(f'rejected {kind}: {reason}',
                                        throttle_duration_sec=1.0)

    def status(self) -> DiagnosticStatus:
        if self._refresh is not None:
            self.values.update(self._refresh())
        s = DiagnosticStatus(level=self.level, name=self.name, message=self.message,
                             hardware_id=self.hardware_id)
        kv = [KeyValue(key=k, value=_fmt(v)) for k, v in self.values.items()]
        kv += [KeyValue(key=f'rejected.{k}', value=str(n)) for k, n in self.rejected.items()]
        if self.last_rejection:
            kv.append(KeyValue(key='last_rejection', value=self.last_rejection))
        s.values = kv
        return s

    def publish(self):
        msg = DiagnosticArray()
        msg.header.stamp = (self._stamp() if self._stamp is not None
                            else self._node.get_clock().now().to_msg())
        msg.status = [self.status()]
        self._pub.publish(msg)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f'{v:.6g}'
    return str(v)


def stamp_seconds(stamp) -> float:
    """builtin_interfaces/Time -> float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def accepted_contact_angles(msg, wheel_names, order, data_time: float, diag: 'Diagnostics'):
    """A ``contact_angles`` message's observed angles (rad per wheel, NaN where not observed),
    or None after counting its rejection in ``diag``: malformed, or its stamp out of order for
    ``order`` (a ``rover_control.model.plausibility.StampOrder``) against the data time (s)."""
    try:
        angles = observed_contact_angles(msg, wheel_names)
    except WheelArrayError as exc:
        diag.reject('contact_angles', str(exc))
        return None
    reason = order.check(stamp_seconds(msg.header.stamp), data_time)
    if reason:
        diag.reject('contact_angles', reason)
        return None
    return angles


def imu_values(msg) -> tuple:
    """A sensor_msgs/Imu as plain floats for ``plausibility.ImuCheck``: (stamp s, orientation
    (x, y, z, w) or None when the message says it carries none (REP 145:
    ``orientation_covariance[0] == -1``), angular velocity (3,) rad/s, linear acceleration (3,)
    m/s^2)."""
    o, w, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
    quat = None if msg.orientation_covariance[0] == -1.0 else (o.x, o.y, o.z, o.w)
    return stamp_seconds(msg.header.stamp), quat, (w.x, w.y, w.z), (a.x, a.y, a.z)


REALTIME_PRIORITY = Param(
    'realtime_priority', 0, 'opt-in SCHED_FIFO priority of every thread of the process, set '
    "once at start-up (the control loop's nodes, as ros2_control's thread_priority: their "
    "callbacks then preempt the other nodes' computation instead of queueing for a core, and "
    'starve every normal process on a busy machine); 0: normal scheduling. Needs root, '
    'CAP_SYS_NICE or an rtprio limit (/etc/security/limits.conf); refused: a warning and '
    'normal scheduling', '', 0, 99, read_only=True)


def set_realtime_priority(priority: int) -> Optional[str]:
    """Put every thread of this process under SCHED_FIFO at ``priority`` (1-99; 0: leave the
    scheduling alone). Threads started later inherit it from the thread that starts them.

    Returns None on success (or for 0), else why it was refused (the process then keeps its
    normal scheduling: a thread already switched is switched back).
    """
    if priority <= 0:
        return None
    if not hasattr(os, 'sched_setscheduler'):
        return 'SCHED_FIFO is not available on this platform'
    try:
        tids = sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:
        tids = [0]
    done = []
    try:
        for tid in tids:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:
                continue          # the thread ended meanwhile
            done.append(tid)
    except OSError as exc:
        for tid in done:
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        return f'SCHED_FIFO {priority} refused ({exc.strerror or exc})'
    return None


def _apply_realtime_priority(node: Node):
    """The node's ``realtime_priority``, unless its ``realtime_priority_waived()`` gives a
    reason not to (the plant: no deadline to meet in a batch run)."""
    if not node.has_parameter(REALTIME_PRIORITY.name):
        return
    priority = int(node.get_parameter(REALTIME_PRIORITY.name).value)
    diag = getattr(node, 'diag', None)
    if priority <= 0:
        if isinstance(diag, Diagnostics):
            diag.values['scheduling'] = 'normal (realtime_priority 0)'
        return
    waived = getattr(node, 'realtime_priority_waived', lambda: None)()
    if waived:
        node.get_logger().info(f'realtime_priority {priority} not applied: {waived}')
        if isinstance(diag, Diagnostics):
            diag.values['scheduling'] = f'normal ({waived})'
        return
    refused = set_realtime_priority(priority)
    if refused:
        node.get_logger().warning(f'{refused}: running with normal scheduling')
        scheduling = f'normal ({refused})'
    else:
        node.get_logger().info(f'all threads under SCHED_FIFO priority {priority}')
        scheduling = f'SCHED_FIFO {priority}'
    if isinstance(diag, Diagnostics):
        diag.values['scheduling'] = scheduling


def run(node_class, args=None, loop=None) -> int:
    """main() of every node: init, construct, realtime priority (when the node declares
    ``realtime_priority``), spin; Ctrl-C and shutdown end it cleanly. ``loop(node,
    executor)``, if given, runs instead of ``executor.spin()`` (the plant's control loop, which
    spins the executor itself while it waits).

    A ValueError from the constructor (bad parameters, bad config) is printed as one clear
    line and the process exits with status 2.
    """
    rclpy.init(args=args)
    node = None
    executor = None
    status = 0
    try:
        node = node_class()
        _apply_realtime_priority(node)
        executor = LeanExecutor()
        executor.add_node(node)
        if loop is None:
            executor.spin()
        else:
            loop(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        status = 2
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status
