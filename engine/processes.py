"""Helpers for the engine's spawned worker processes."""

from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """End this process when its parent dies, so that simulation workers never outlive a killed job.

    Linux only (prctl PR_SET_PDEATHSIG); elsewhere a no-op. Called first thing in a spawned worker.
    """
    if not sys.platform.startswith("linux"):
        return
    parent = os.getppid()
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def single_thread_torch() -> None:
    """One torch thread per process: the workers already use every core."""
    import torch

    torch.set_num_threads(1)
