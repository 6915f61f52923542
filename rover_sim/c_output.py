"""Keep what C code prints on the process's stdout and stderr (descriptors 1 and 2) off them.

pybullet prints from C: its build time when the module is imported (on stderr) and
``argv[0]=`` when a client connects (on stdout), straight to the file descriptors, where
Python's ``sys.stdout`` redirection does not reach. On a node's console (``ros2 run``, a
launch file's ``output='screen'``) that is noise at every start. ``captured_c_output()``
points both descriptors at a temporary file for the length of a ``with`` block, flushes C's
stdio buffers before pointing them back (to a pipe or a file stdout is fully buffered, so the
text would otherwise come out later, at exit), and hands back what was printed, for the caller
to log at debug level.
"""

from __future__ import annotations

from contextlib import contextmanager, ExitStack
import ctypes
import os
import sys
import tempfile

try:
    _LIBC = ctypes.CDLL(None)
except OSError:  # pragma: no cover - no C library to flush through
    _LIBC = None


def _flush():
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError):   # no such stream, or a closed one
            pass
    if _LIBC is not None:
        _LIBC.fflush(None)


class CapturedOutput:
    """What the ``with`` block printed (``text``, stripped; set when the block ends)."""

    def __init__(self):
        self.text = ''


@contextmanager
def captured_c_output(fds=(1, 2)):
    """Capture descriptors ``fds`` (C and Python output alike) for the ``with`` block."""
    out = CapturedOutput()
    _flush()
    with ExitStack() as stack:
        tmp = stack.enter_context(tempfile.TemporaryFile(mode='w+b'))
        saved = []
        try:
            for fd in fds:
                try:
                    saved.append((fd, os.dup(fd)))
                except OSError:        # the descriptor is not open: nothing to keep clean
                    continue
                os.dup2(tmp.fileno(), fd)
            yield out
        finally:
            _flush()
            for fd, copy in saved:
                os.dup2(copy, fd)
                os.close(copy)
            tmp.seek(0)
            out.text = tmp.read().decode(errors='replace').strip()
