"""A node process's real-time settings: SCHED_FIFO priority, CPU affinity, memory locking.

What ros2_control's controller manager does for its control thread (``thread_priority``,
``cpu_affinity``, ``lock_memory``), for the whole process of an aphi node in ``sim.mode =
realtime`` (every node is on the 250 Hz chain: simulator -> pom -> ft_bridge -> nmpc ->
rotorcraft -> simulator, with the maneuver's reference and the admittance beside it):

- ``realtime.priority`` > 0: every thread of the process (the executor's, the middleware's
  receive and event threads) gets SCHED_FIFO at that priority, and threads started later
  inherit it.  A FIFO thread runs as soon as its message arrives, ahead of every thread of the
  default scheduler (the recorder, a build, another user's job), and is not time-sliced against
  them; the kernel's real-time throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by
  default) still leaves the rest of the machine a share.
- ``realtime.cpu_affinity``: the CPUs the process may run on (every thread).
- ``realtime.lock_memory``: ``mlockall(MCL_CURRENT | MCL_FUTURE)``.
- ``realtime.freeze_gc``: one full garbage collection, then ``gc.freeze()``: every object of the
  start-up (the model, the solver, rclpy's) moves to the permanent generation, so the collector's
  later full passes skip them (a first full pass took 12-24 ms per node, measured: on the wall
  clock, a burst of misses).

Not permitted (no CAP_SYS_NICE and an ``rtprio`` limit below the priority, or RLIMIT_MEMLOCK):
a warning that says how to allow it (README, "Real-time mode"), and the node runs on without
it.  A CPU the process may not use is a ConfigError.  No rclpy: the OS calls only.
"""
from __future__ import annotations

import ctypes
import gc
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

from aphi_base.errors import ConfigError

MCL_CURRENT, MCL_FUTURE = 1, 2
HINT_PRIORITY = ("allow it with CAP_SYS_NICE or an rtprio limit >= {prio} for the user "
                 "(/etc/security/limits.conf: '<user> - rtprio 98'; README, Real-time mode)")
HINT_MEMLOCK = ("allow it with CAP_IPC_LOCK or a memlock limit (/etc/security/limits.conf: "
                "'<user> - memlock unlimited'; README, Real-time mode)")


@dataclass(frozen=True)
class RtSettings:
    """``realtime.*`` of one node (config/schema/realtime.yaml)."""

    priority: int
    """SCHED_FIFO priority, 1..98; 0 = the default scheduler."""
    cpu_affinity: tuple[int, ...]
    """CPUs the process may run on; () = unchanged."""
    lock_memory: bool
    freeze_gc: bool = False

    @property
    def any(self) -> bool:
        return bool(self.priority or self.cpu_affinity or self.lock_memory or self.freeze_gc)


def rt_settings_from(flat: Mapping, source: str) -> RtSettings:
    """The settings from a node's flat parameters (``realtime.*``, validated by the schema).

    Raises ConfigError for a CPU this process may not run on (the machine's, not the schema's)."""
    cpus = tuple(int(c) for c in flat["realtime.cpu_affinity"])
    allowed = sorted(os.sched_getaffinity(0))
    bad = [c for c in cpus if c not in allowed]
    if bad:
        raise ConfigError(source, "realtime.cpu_affinity", list(cpus), f"CPUs among {allowed} (this machine)")
    return RtSettings(priority=int(flat["realtime.priority"]), cpu_affinity=cpus,
                      lock_memory=bool(flat["realtime.lock_memory"]), freeze_gc=bool(flat["realtime.freeze_gc"]))


def thread_ids(pid: int | str = "self") -> list[int]:
    """The kernel thread ids of process ``pid`` (Linux /proc)."""
    return sorted(int(t.name) for t in Path(f"/proc/{pid}/task").iterdir())


def apply(settings: RtSettings, warn: Callable[[str], None], pid: int | str = "self") -> dict:
    """Apply ``settings`` to every thread of process ``pid``; what could not be done goes to
    ``warn`` with the way to allow it.  Returns ``{scheduler: 'fifo' | 'other', priority,
    cpu_affinity: [...] | None, memory_locked, gc_frozen}`` as it is after the call (the garbage
    collector's freeze is this process's: ``pid`` 'self' only)."""
    tids = thread_ids(pid)
    fifo = False
    if settings.priority:
        try:
            for tid in tids:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(settings.priority))
            fifo = True
        except PermissionError:
            for tid in tids:  # all or none: a half-FIFO process would starve its own other threads
                _set_other(tid)
            warn(f"real-time priority {settings.priority} (SCHED_FIFO) not permitted: running on the default "
                 f"scheduler; " + HINT_PRIORITY.format(prio=settings.priority))
    if settings.cpu_affinity:
        for tid in tids:
            os.sched_setaffinity(tid, settings.cpu_affinity)
    locked = False
    if settings.lock_memory:
        if pid != "self":
            raise ValueError("rt_setup.apply: memory is locked by the process itself (pid 'self')")
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            locked = True
        else:
            warn(f"memory locking (mlockall) failed: {os.strerror(ctypes.get_errno())}; running unlocked; "
                 + HINT_MEMLOCK)
    frozen = 0
    if settings.freeze_gc and pid == "self":
        gc.collect()
        gc.freeze()
        frozen = gc.get_freeze_count()
    return {"scheduler": "fifo" if fifo else "other", "priority": settings.priority if fifo else 0,
            "cpu_affinity": sorted(os.sched_getaffinity(tids[0])) if settings.cpu_affinity else None,
            "memory_locked": locked, "gc_frozen": frozen}


def _set_other(tid: int) -> None:
    try:
        os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
    except (PermissionError, ProcessLookupError):
        pass


def for_node(node) -> dict | None:
    """Apply the ``realtime.*`` settings of ``node`` (an AphiNode) to its process in realtime mode
    (None in lockstep, or with nothing to set; also kept as ``node.rt_applied``); its logger warns
    what is not permitted."""
    if node.param("sim.mode") != "realtime":
        return None
    settings = rt_settings_from({k: node.param(k) for k in ("realtime.priority", "realtime.cpu_affinity",
                                                             "realtime.lock_memory", "realtime.freeze_gc")},
                                f"parameters of node '{node.NAME}'")
    if not settings.any:
        return None
    logger = node.get_logger()
    got = apply(settings, logger.warning)
    logger.info(f"real-time settings: scheduler {got['scheduler']}"
                + (f" priority {got['priority']}" if got["priority"] else "")
                + (f", CPUs {got['cpu_affinity']}" if got["cpu_affinity"] else "")
                + (", memory locked" if got["memory_locked"] else "")
                + (f", {got['gc_frozen']} objects frozen for the garbage collector" if got["gc_frozen"] else ""))
    node.rt_applied = got
    return got
