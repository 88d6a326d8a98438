"""PyBullet, imported without its "pybullet build time" banner.

The C extension prints the banner with C stdio, past ``sys.stdout``, and the C library may hold it
in its buffer until the process exits; it is therefore written, and flushed, while the file
descriptors point at /dev/null. Every module of the package imports PyBullet from here, so that no
command shows the banner.
"""

from __future__ import annotations

import ctypes
import os
import sys
from contextlib import contextmanager

_LIBC = ctypes.CDLL(None)


@contextmanager
def silenced(*fds: int):
    """Send the process's file descriptors ``fds`` (1: stdout, 2: stderr) to /dev/null for the
    block, C-level writes included (the C library's buffers are flushed before they are restored)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    try:
        with open(os.devnull, "w") as devnull:
            for fd in fds:
                os.dup2(devnull.fileno(), fd)
            yield
    finally:
        _LIBC.fflush(None)
        for fd, copy in zip(fds, saved):
            os.dup2(copy, fd)
            os.close(copy)


with silenced(1, 2):
    import pybullet
    from pybullet_utils import bullet_client

__all__ = ["bullet_client", "pybullet", "silenced"]
