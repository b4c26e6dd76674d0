"""Imports that would otherwise print on stdout, kept quiet (stdout carries only what a command prints)."""

from __future__ import annotations

import os
import sys


def import_pybullet_quietly():
    """``import pybullet`` without its "pybullet build time: ..." banner, which the C extension
    prints with ``printf`` when it loads (it would land in the middle of a command's stdout, e.g.
    ``--json`` output or a piped leaderboard). Its stdout and stderr are ``os.devnull`` while it
    loads; an import error still raises as usual."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    import ctypes

    try:
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        saved = [os.dup(1), os.dup(2)]
    except (OSError, ValueError, AttributeError):  # no usable stdout/stderr: nothing to protect
        import pybullet

        return pybullet
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        import pybullet

        ctypes.CDLL(None).fflush(None)  # C's buffers hold the banner when the output is a pipe
    finally:
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)
    return pybullet
