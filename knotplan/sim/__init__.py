"""Simulation of the paper's robot cell in pybullet: the RV-6SL arm, its gripper, the rope,
the primitive motions, the executor and the closed loop.

pybullet prints its build time on standard error when it is first imported; this package
imports it once with the output file descriptors pointed at ``os.devnull`` (and the C
library's buffers flushed there), so no command prints the banner.
"""

from __future__ import annotations

import ctypes
import os
import sys


def _import_pybullet_quietly() -> None:
    if "pybullet" in sys.modules:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in saved:
            os.dup2(devnull, fd)
        import pybullet  # noqa: F401

        ctypes.CDLL(None).fflush(None)
    finally:
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


_import_pybullet_quietly()
