"""Live goals of the maneuver: each replaces the reference trajectory from the period it is taken
in, starting from the reference in force then (pure; the maneuver node takes them from topics and
services, a script can call them the same way).

- a goal pose (tip position in F_W, or in a surface frame F_S, and yaw): a rest-to-rest quintic
  from the reference position at t_now to the goal, over max(distance / speed, min duration);
  the force reference in force stays;
- a force reference f_r (F_S, N): from t_now on, the motion reference unchanged;
- a phase of the loaded scenario (approach, push, slide, retract): the scenario's script from
  that phase's start, shifted to t_now, its first segment starting from the reference in force.

A scenario run is this script: its phases in order, at their times.  The reference jumps in
velocity when a goal interrupts a moving segment (every segment is rest-to-rest).
"""
from __future__ import annotations

import math

import numpy as np

from aphi_base.trajectory import Waypoint, WaypointTrajectory

GOAL_PHASE = "goal"


class GoalError(ValueError):
    """A goal that cannot be taken (non-finite, unknown frame or phase)."""


def surface_to_world(p_surface, yaw_surface_rad: float, p_world_origin, R_world_surface):
    """(p_world (3,), yaw_world) of a pose given in a surface frame (m, rad)."""
    R = np.asarray(R_world_surface, dtype=float)
    p = np.asarray(p_world_origin, dtype=float) + R @ np.asarray(p_surface, dtype=float)
    return p, float(yaw_surface_rad + math.atan2(R[1, 0], R[0, 0]))


def _finite(values, what: str) -> tuple:
    out = tuple(float(v) for v in values)
    if not all(math.isfinite(v) for v in out):
        raise GoalError(f"{what}: not finite {out}")
    return out


def goal_pose(active: WaypointTrajectory, t_now: float, p_goal_world, yaw_goal_rad: float, *,
              speed_mps: float, min_duration_s: float) -> WaypointTrajectory:
    """The trajectory to a goal pose (F_W) from the reference of ``active`` at ``t_now`` (s)."""
    goal = _finite(p_goal_world, "goal position")
    yaw_goal = _finite([yaw_goal_rad], "goal yaw")[0]
    p_now, _, _, yaw_now = active.sample(t_now)
    duration = max(min_duration_s, float(np.linalg.norm(np.subtract(goal, p_now))) / speed_mps)
    wps = [Waypoint(t_now, tuple(float(x) for x in p_now), yaw_now),
           Waypoint(t_now + duration, goal, yaw_goal)]
    steps = [(t_now, tuple(active.force(t_now)))]
    return WaypointTrajectory(wps, steps, [(t_now, GOAL_PHASE)], source=active.source)


def force_reference(active: WaypointTrajectory, t_now: float, f_surface) -> WaypointTrajectory:
    """``active`` with the force reference ``f_surface`` (F_S, N) from ``t_now`` on."""
    f = _finite(f_surface, "force reference")
    steps = [s for s in active.force_steps if s[0] < t_now] + [(t_now, f)]
    return WaypointTrajectory(list(active.waypoints), steps, list(active.phases), source=active.source)


def phase(script: WaypointTrajectory, active: WaypointTrajectory, t_now: float,
          name: str) -> WaypointTrajectory:
    """The scenario ``script`` from the start of its phase ``name``, shifted to ``t_now`` and
    starting from the reference of ``active`` there."""
    starts = [t for t, n in script.phases if n == name]
    if not starts:
        raise GoalError(f"phase {name!r}: the scenario has {[n for _, n in script.phases]}")
    t_phase = starts[0]
    shift = t_now - t_phase
    p_now, _, _, yaw_now = active.sample(t_now)
    later = [w for w in script.waypoints if w.t > t_phase]
    if not later:  # the phase holds the last waypoint: go there
        last = script.waypoints[-1]
        later = [Waypoint(t_phase + 1e-3, last.p_world_ee, last.yaw_rad)]
    wps = [Waypoint(t_now, tuple(float(x) for x in p_now), yaw_now)]
    wps += [Waypoint(w.t + shift, w.p_world_ee, w.yaw_rad) for w in later]
    steps = [(t_now, tuple(script.force(t_phase)))]
    steps += [(t + shift, f) for t, f in script.force_steps if t > t_phase]
    phases = [(t_now, name)] + [(t + shift, n) for t, n in script.phases if t > t_phase]
    return WaypointTrajectory(wps, steps, phases, source=script.source)
