"""Launch-free process management: start node executables as ``ros2 run`` does, stop them by PID.

There is no launch system here (and users' scripts shouldn't need one): a ``ProcessGroup``
starts each executable from ``<prefix>/lib/rover_control/`` with ``--ros-args``, writes its
output to a log file, and stops every process it started, by PID, when it leaves its ``with``
block, on Ctrl-C, or when the interpreter exits.

``claim_ros_domain()`` picks a ROS_DOMAIN_ID no other run on this machine holds (a lock file
per id), so tests, benchmarks and demos running side by side never hear each other.
"""

from __future__ import annotations

import atexit
from contextlib import contextmanager
import fcntl
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
from typing import Iterable, Iterator, Mapping, Optional, Sequence

PACKAGE = 'rover_control'
LOCK_DIR = Path(os.environ.get('ROVER_CONTROL_LOCK_DIR', '/tmp/rover_control_ros_domains'))


class DomainClaim:
    """A ROS_DOMAIN_ID held for this process's lifetime (released on ``release()``/exit)."""

    def __init__(self, domain_id: int, handle):
        self.domain_id = domain_id
        self._handle = handle

    def release(self):
        if self._handle is not None:
            self._handle.close()
            self._handle = None


def claim_ros_domain(lo: int = 1, hi: int = 100) -> DomainClaim:
    """Hold a free ROS domain id in [lo, hi] (Fast DDS port arithmetic allows up to 232)."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(range(lo, hi + 1))
    random.SystemRandom().shuffle(ids)
    for domain in ids:
        handle = open(LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        handle.write(f'{os.getpid()}\n')
        handle.flush()
        return DomainClaim(domain, handle)
    raise RuntimeError(f'no free ROS domain id in [{lo}, {hi}] (locks in {LOCK_DIR})')


def ros_env(domain_id: int, base: Optional[Mapping[str, str]] = None) -> dict:
    """Environment for a child: the domain, localhost-only discovery, Fast DDS over UDP,
    unbuffered output.

    UDP over the loopback, not Fast DDS's shared-memory transport, unless the caller's
    environment sets ``FASTDDS_BUILTIN_TRANSPORTS``: with shared memory (Fast DDS 2.14, as in
    these wheels) a SIGKILLed process can leave the others unable to talk to the node restarted
    in its place (eProsima/Fast-DDS#5053, #5469). A fault test saw it here: a restarted
    torque_optimizer joined the graph but got no input for 30 s. In ``rover_bench pipeline``
    UDP cost 0.1 ms of median latency and 157% of CPU against 150% at 100 Hz, and missed fewer
    cycles at 250 Hz."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    return env


@contextmanager
def private_ros(init: bool = True, args: Optional[Sequence[str]] = None) -> Iterator[DomainClaim]:
    """This process (and the children it starts with ``os.environ``) in a domain of its own:
    ``claim_ros_domain``, ``ros_env`` into ``os.environ``, and with ``init`` rclpy initialised
    with ``args``. On leaving, rclpy is shut down (if anything initialised it) and the domain
    released, also on an exception. Yields the DomainClaim."""
    import rclpy
    claim = claim_ros_domain()
    try:
        os.environ.update(ros_env(claim.domain_id))
        if init:
            rclpy.init(args=args)
        yield claim
    finally:
        rclpy.try_shutdown()
        claim.release()


def executable(name: str) -> Path:
    """Path of an installed executable of this package: ``<prefix>/lib/rover_control/<name>``,
    the prefix being each AMENT_PREFIX_PATH entry (a colcon install) or this interpreter's."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    tried = []
    for prefix in prefixes:
        path = Path(prefix) / 'lib' / PACKAGE / name
        if path.is_file() and os.access(path, os.X_OK):
            return path
        tried.append(str(path))
    raise FileNotFoundError(f'executable {name!r} not installed; looked for: ' + ', '.join(tried))


def _yaml_scalar(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        text = repr(value)
        return text if any(c in text for c in '.eEn') else text + '.0'
    if isinstance(value, int):
        return str(value)
    return "'" + str(value).replace("'", "''") + "'"


def node_command(exe: str, params_files: Iterable[str] = (), params: Optional[Mapping] = None,
                 remaps: Optional[Mapping[str, str]] = None,
                 extra_ros_args: Iterable[str] = ()) -> list:
    """``[exe, '--ros-args', '--params-file', f, '-p', 'k:=v', '-r', 'a:=b', ...]``."""
    cmd = [str(executable(exe)) if os.sep not in exe else exe, '--ros-args']
    for f in params_files:
        cmd += ['--params-file', str(f)]
    for k, v in (params or {}).items():
        cmd += ['-p', f'{k}:={_yaml_scalar(v)}']
    for a, b in (remaps or {}).items():
        cmd += ['-r', f'{a}:={b}']
    cmd += list(extra_ros_args)
    return cmd


def _die_with_parent(sig: int = signal.SIGTERM):
    """In the child (before exec, or first thing in a worker process): send it ``sig`` if the
    parent dies (even by SIGKILL), so nothing outlives the script that started it (Linux prctl
    PR_SET_PDEATHSIG)."""
    try:
        import ctypes
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, sig)
    except OSError:
        pass


class NodeProcess:
    """One child process, its output in ``log_path``."""

    def __init__(self, name: str, cmd: list, env: Mapping[str, str], log_path: Path):
        self.name = name
        self.cmd = cmd
        self.log_path = Path(log_path)
        self._log = open(self.log_path, 'wb')
        self.proc = subprocess.Popen(cmd, env=dict(env), stdout=self._log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True, preexec_fn=_die_with_parent)
        self.pid = self.proc.pid

    @property
    def running(self) -> bool:
        return self.proc.poll() is None

    @property
    def returncode(self) -> Optional[int]:
        return self.proc.poll()

    def cpu_seconds(self) -> Optional[float]:
        """User + system CPU time used so far (s), from /proc; None once it has exited."""
        try:
            with open(f'/proc/{self.pid}/stat') as f:
                fields = f.read().rsplit(')', 1)[1].split()
        except (FileNotFoundError, ProcessLookupError, IndexError):
            return None
        ticks = os.sysconf('SC_CLK_TCK')
        return (int(fields[11]) + int(fields[12])) / ticks   # utime, stime (fields 14, 15)

    def stop(self, timeout: float = 5.0) -> Optional[int]:
        """SIGINT (a clean rclpy shutdown), then SIGTERM, then SIGKILL, to this PID only."""
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 2.0)):
            if self.proc.poll() is not None:
                break
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        self._log.close()
        return self.proc.poll()

    def log_text(self) -> str:
        if not self._log.closed:
            self._log.flush()
        try:
            return self.log_path.read_text(errors='replace')
        except FileNotFoundError:
            return ''


class ProcessGroup:
    """Processes started together and stopped together (reverse order), always.

    Args:
        log_dir: where each process's log goes (``<name>.log``).
        env: the environment for the children (see ``ros_env``).
    """

    def __init__(self, log_dir: Path, env: Mapping[str, str]):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(env)
        self.procs: dict = {}
        atexit.register(self.stop_all)

    def start(self, name: str, cmd: list) -> NodeProcess:
        """Start ``cmd`` as ``name`` (a name already running is stopped first)."""
        if name in self.procs and self.procs[name].running:
            self.procs[name].stop()
        proc = NodeProcess(name, cmd, self.env, self.log_dir / f'{name}.log')
        self.procs[name] = proc
        return proc

    def start_node(self, exe: str, name: Optional[str] = None, **kw) -> NodeProcess:
        """Start an installed executable with ``node_command(exe, **kw)``."""
        return self.start(name or exe, node_command(exe, **kw))

    def stop(self, name: str) -> Optional[int]:
        return self.procs[name].stop()

    def stop_all(self):
        for proc in reversed(list(self.procs.values())):
            if proc.running:
                proc.stop()

    def dead(self) -> list:
        """Names of processes that have exited."""
        return [n for n, p in self.procs.items() if not p.running]

    def logs(self, tail: int = 40) -> str:
        out = []
        for name, proc in self.procs.items():
            lines = proc.log_text().splitlines()[-tail:]
            out.append(f'--- {name} (pid {proc.pid}, rc {proc.returncode}) ---')
            out.extend(lines)
        return '\n'.join(out)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop_all()
