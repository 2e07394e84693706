"""Scenario option ``feasibility:``: what a hybrid task does when the rotors cannot do what it asks.

    feasibility:
      on_infeasible: limit_push    # fly (default: the task as written, the thesis) | limit_push
      push_margin: 0.8             # with limit_push: the push flown, as a fraction of the largest
                                   # feasible level push on this surface (default 0.8)

The feasibility check (:mod:`aphi.feasibility`) asks whether the rotors can hold the
push, the slide's friction and the disturbances at level attitude.  A slide on a wall whose
friction the rotors cannot overcome at the requested push (issue 12: mu = 1.5 at 4 N needs 6 N
along the wall) is flown regardless by default: the tool sticks, the robot tilts to drag it and
hops along the wall (9 contact losses on that wall).  With ``limit_push`` the run pushes at
``push_margin`` times the largest push the check finds feasible instead, so the slide becomes
feasible; the change is printed before the run and recorded in metrics.json
(``feasibility.push_limited``), never silent.  The default margin 0.8 leaves thrust for what the
static check does not see (the slide's accelerations, stick-slip): on the mu = 1.5 wall, 0.8 and
0.95 gave 0 losses with the observer off and on, 0.9 one 12 ms loss with it on (1.38 N of push
is close to the contact switch's threshold while the tool slips).  Only the hybrid controller has a force reference
to limit, and the limit is applied to the force steps of a surface-frame task (y_S is the
normal), so both are required (ConfigError otherwise).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

BLOCK = "feasibility"
ACTIONS = ("fly", "limit_push")
MARGIN_RANGE = (0.1, 1.0)


@dataclass(frozen=True)
class PushLimit:
    """The ``scenario.feasibility`` block."""

    on_infeasible: str
    """'fly' (the task as written) or 'limit_push'."""
    push_margin: float
    """Fraction (MARGIN_RANGE) of the largest feasible level push flown with 'limit_push'."""


def parse(r, controller: str, frame: str) -> PushLimit | None:
    """The block of the scenario Reader ``r`` (None when absent); ConfigError naming
    ``scenario.feasibility.<key>``."""
    if not r.has(BLOCK):
        return None
    sec = r.section(BLOCK)
    for k in sec.keys():
        if k not in ("on_infeasible", "push_margin"):
            raise sec.error(k, sec.raw(k), "one of ['on_infeasible', 'push_margin']")
    action = sec.string("on_infeasible", choices=ACTIONS) if sec.has("on_infeasible") else "fly"
    margin = sec.number("push_margin", lo=MARGIN_RANGE[0], hi=MARGIN_RANGE[1]) if sec.has("push_margin") else 0.8
    if action == "limit_push":
        if controller != "hybrid":
            raise sec.error("on_infeasible", action, "'fly' for a controller without a force reference "
                                                     f"(only hybrid has one; got {controller!r})")
        if frame != "surface":
            raise sec.error("on_infeasible", action, "'fly' unless scenario.frame is 'surface' "
                                                     f"(the push is the force steps' y_S; got frame {frame!r})")
    return PushLimit(action, float(margin))


def limited(scenario, report: dict):
    """``scenario`` (surface frame) with every push deeper than ``push_margin`` times the report's
    ``push_max_level_N`` scaled back to it (each force step's vector scaled, its direction kept),
    and ``push_requested_n`` set; ``scenario`` itself when its option is not 'limit_push' or the
    report says feasible."""
    pl = scenario.push_limit
    if pl is None or pl.on_infeasible != "limit_push" or report["feasible"]:
        return scenario
    f_max = pl.push_margin * report["push_max_level_N"]
    steps = []
    for t, f in scenario.force_steps:
        push = -f[1]
        scale = f_max / push if push > f_max else 1.0
        steps.append((t, tuple(float(x) * scale for x in f)))
    return dataclasses.replace(scenario, force_steps=tuple(steps),
                               push_requested_n=scenario.push_n)


def summary(scenario) -> dict | None:
    """metrics.json's ``feasibility.push_limited`` of a limited run (None: flown as written)."""
    if scenario.push_requested_n is None:
        return None
    return {"requested_N": scenario.push_requested_n, "flown_N": scenario.push_n,
            "push_margin": scenario.push_limit.push_margin}


def text(scenario) -> str | None:
    """The console line of a limited run (None: flown as written)."""
    s = summary(scenario)
    if s is None:
        return None
    return (f"feasibility: push limited from {s['requested_N']:.2f} N to {s['flown_N']:.2f} N "
            f"({s['push_margin']:g} of the largest feasible level push; scenario.feasibility.on_infeasible: limit_push)")
