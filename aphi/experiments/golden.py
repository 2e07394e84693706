"""``aphi golden [--update] [--runs A,B,...] [--file PATH]``: the golden regression runs.

Twelve short runs, controller (cascaded, impedance, hybrid) x task (push, slide) x wall (low,
high), in-process with estimated feedback (pom's ESKF and the F/T filter on the simulated
sensors, seed 0), each a shortened version of its campaign scenario (same controller, wall,
weights and force reference): the tip starts 10 cm in front of the wall face (y = 2.40 m) and
approaches it on a quintic to y = 2.55 m at t = 5.5 s (first touch at about 3.2 s at about
0.048 m/s, the campaign's approach speed); the hybrid runs hold y = 2.55 m with f_r,y = -4 N,
cascaded and impedance push the desired y on to 3.17 m by t = 7.5 s (2.5 + 4/K); slides move
0.3 m along +x ([6, 9] s hybrid, [7.5, 9.5] s others).  9 s (hybrid push) or 10 s simulated.

Each run's metrics (aphi/experiments/metrics.py) are compared with the stored ones
(test/data/golden_runs.json) key by key, :data:`KEYS`: |new - old| <= max(rel |old|, floor);
counts (losses, bounces, mode switches, solver failures) must be equal; a value present on one
side only is a regression.  The floors are the resolution of the value (a control step for times)
or the level below which it is noise.  The runs are deterministic on one machine and QP build;
the tolerances absorb the difference between the AVX2 and generic BLASFEO builds (docs/METRICS.md).

Without ``--update`` the command only checks (exit 1 on any regression); ``--update`` rewrites
the stored file (always printing the old and new numbers of every key first).  Nothing else writes it.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from aphi.experiments.metrics import METRICS_VERSION, compute_metrics

CONTROLLERS = ("cascaded", "impedance", "hybrid")
TASKS = ("push", "slide")
WALLS = ("low", "high")
RUNS = tuple(f"{c}_{t}_{w}" for c in CONTROLLERS for t in TASKS for w in WALLS)
GOLDEN_SEED = 0
GOLDEN_FILE = Path(__file__).resolve().parents[2] / "test" / "data" / "golden_runs.json"
Z_M = 1.5
Y_START_M = 2.40
Y_HOLD_M = 2.55
Y_PUSH_M = 3.17
T_APPROACH_S = 5.5
T_PUSH_END_S = 7.5
SLIDE_M = 0.3


@dataclass(frozen=True)
class Key:
    """One compared metric: its path in metrics.json and its tolerance."""

    path: tuple[str, ...]
    """Keys into the metrics object, e.g. ("contact", "losses")."""
    rel: float = 0.0
    """Relative tolerance (of |old|)."""
    floor: float = 0.0
    """Absolute tolerance floor (the key's unit); counts use 0: equal."""

    @property
    def name(self) -> str:
        return self.path[-1]

    def get(self, metrics: dict):
        v = metrics
        for k in self.path:
            if not isinstance(v, dict) or k not in v:
                return None
            v = v[k]
        return v

    def tolerance(self, old: float) -> float:
        return max(self.rel * abs(old), self.floor)


KEYS = (
    Key(("contact", "first_contact_s"), 0.0, 0.02),
    Key(("contact", "contact_established_s"), 0.0, 0.02),
    Key(("contact", "touchdown_bounces")),
    Key(("contact", "touchdown_out_of_contact_s"), 0.05, 0.008),
    Key(("contact", "touchdown_longest_spell_s"), 0.05, 0.008),
    Key(("contact", "impact_peak_N"), 0.05, 0.5),
    Key(("contact", "losses")),
    Key(("contact", "mean_normal_force_N"), 0.01, 0.02),
    Key(("contact", "normal_force_ss_N"), 0.01, 0.02),
    Key(("contact", "normal_force_rmse_N"), 0.05, 0.01),
    Key(("contact", "normal_force_rmse_settling_N"), 0.05, 0.01),
    Key(("contact", "force_rmse_N"), 0.05, 0.01),
    Key(("contact", "force_ss_error_N"), 0.05, 0.02),
    Key(("contact", "force_overshoot_N"), 0.05, 0.1),
    Key(("counters", "mode_switches")),
    Key(("solver_failures",)),
    Key(("tracking", "position_rmse_m"), 0.05, 0.0005),
    Key(("tracking", "slide_final_error_m"), 0.05, 0.002),
    Key(("tracking", "attitude_max_deg"), 0.05, 0.05),
)
"""The compared keys with (relative tolerance, absolute floor); see the module doc."""


def golden_scenario(name: str):
    """The short :class:`~aphi.scenario.Scenario` of golden run ``name`` (see the module doc)."""
    from aphi.scenario import load_scenario

    if name not in RUNS:
        raise ValueError(f"unknown golden run {name!r}; valid: {list(RUNS)}")
    controller, task, _ = name.split("_")
    base = load_scenario(name)
    times = [0.0, T_APPROACH_S]
    pos = [(0.0, Y_START_M, Z_M), (0.0, Y_HOLD_M, Z_M)]
    y_end = Y_HOLD_M
    if controller != "hybrid":
        times.append(T_PUSH_END_S)
        pos.append((0.0, Y_PUSH_M, Z_M))
        y_end = Y_PUSH_M
    phases = [(0.0, "approach"), (3.0, "push")]
    duration = 9.0
    if task == "slide":
        t0, t1 = (6.0, 9.0) if controller == "hybrid" else (T_PUSH_END_S, 9.5)
        if controller == "hybrid":
            times.append(t0)
            pos.append((0.0, y_end, Z_M))
        times.append(t1)
        pos.append((SLIDE_M, y_end, Z_M))
        phases.append((t0, "slide"))
        duration = 10.0
    elif controller != "hybrid":
        duration = 10.0
    return replace(base, name=f"golden_{name}", duration_s=duration, seed=GOLDEN_SEED,
                   waypoint_times_s=tuple(times), waypoint_positions_m=tuple(pos),
                   waypoint_yaws_deg=tuple(0.0 for _ in times), phases=tuple(phases),
                   frame="world")  # F_W waypoints on the thesis walls (R_S = I: the forces are F_S too)


def world_extra() -> dict:
    """The golden runs' world over the scenario's: the start 10 cm in front of the wall."""
    return {"world": {"start_position": [0.0, Y_START_M, Z_M]}}


def run_golden(name: str, *, scenario_hook=None, admittance=None, wrap_controller=None) -> dict:
    """The metrics of golden run ``name``.

    Hooks (for the mutation tests): ``scenario_hook(scenario) -> scenario`` (e.g. other weights),
    ``admittance`` (the cascaded outer loop's parameters), ``wrap_controller(controller) ->
    controller`` (the controller inside the loop's safety supervisor, called ``step(inp, ref)``
    on each control step)."""
    from aphi.experiments.loop import build_closed_loop, scenario_world

    s = golden_scenario(name)
    if scenario_hook is not None:
        s = scenario_hook(s)
    loop, robot, nmpc = build_closed_loop(s, GOLDEN_SEED, truth=False, world_extra=world_extra(),
                                          admittance=admittance)
    if wrap_controller is not None:
        loop.faulty.controller = wrap_controller(loop.faulty.controller)
    log = loop.run(s.duration_s)
    return compute_metrics(log, s, nmpc=nmpc, robot=robot, mode="inprocess", feedback="estimated",
                           seed=GOLDEN_SEED, admittance=admittance,
                           surface=scenario_world(s, world_extra()).wall)


def pick(metrics: dict) -> dict:
    """{key name: value} of :data:`KEYS` from a metrics object."""
    return {k.name: k.get(metrics) for k in KEYS}


def compare(new: dict, old: dict) -> list[dict]:
    """One row per key of :data:`KEYS`: {key, old, new, tolerance, ok} (``new``/``old`` from :func:`pick`)."""
    rows = []
    for k in KEYS:
        a, b = old.get(k.name), new.get(k.name)
        if a is None or b is None:
            ok, tol = a is None and b is None, None
        else:
            tol = k.tolerance(float(a))
            ok = math.isfinite(float(b)) and abs(float(b) - float(a)) <= tol + 1e-12
        rows.append({"key": k.name, "old": a, "new": b, "tolerance": tol, "ok": bool(ok)})
    return rows


def regressions(new: dict, old: dict) -> list[dict]:
    """The rows of :func:`compare` that fail."""
    return [r for r in compare(new, old) if not r["ok"]]


def load_golden(path: Path = GOLDEN_FILE) -> dict:
    """{run: {key: value}} of the stored file; ValueError naming the problem if unusable."""
    if not path.is_file():
        raise ValueError(f"golden file {path} not found (run `aphi golden --update` from a source checkout)")
    data = json.loads(path.read_text())
    if data.get("metrics_version") != METRICS_VERSION:
        raise ValueError(f"golden file {path} has metrics_version {data.get('metrics_version')}, current "
                         f"{METRICS_VERSION}: the definitions changed, review and run `aphi golden --update`")
    return data["runs"]


def _fmt(x) -> str:
    if x is None:
        return "null"
    return str(x) if isinstance(x, int) else f"{x:.6g}"


def table(name: str, rows: list[dict], stored: bool = True) -> list[str]:
    """The printed lines of one run: key, old, new, tolerance, verdict (``stored`` False: the
    run has no stored numbers yet, every row is new)."""
    out = [f"{name}:" if stored else f"{name} (no stored numbers):"]
    for r in rows:
        tol = "equal" if r["tolerance"] == 0.0 else ("-" if r["tolerance"] is None else f"+-{r['tolerance']:.3g}")
        verdict = "ok" if r["ok"] else ("REGRESSION" if stored else "new")
        out.append(f"  {r['key']:<28} old {_fmt(r['old']):>12}  new {_fmt(r['new']):>12}  {tol:>10}  {verdict}")
    return out


def parse_args(argv):
    p = argparse.ArgumentParser(prog="aphi golden", description="Run the golden regression runs and compare "
                                "them with the stored numbers (--update: store the new ones).")
    p.add_argument("--update", action="store_true", help="rewrite the golden file with the new numbers")
    p.add_argument("--runs", help=f"comma-separated subset of {', '.join(RUNS)} (default: all)")
    p.add_argument("--file", default=str(GOLDEN_FILE), help=f"golden file (default {GOLDEN_FILE})")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    names = list(RUNS) if not args.runs else [n.strip() for n in args.runs.split(",") if n.strip()]
    unknown = [n for n in names if n not in RUNS]
    if unknown:
        print(f"aphi golden: unknown run(s) {unknown}; valid: {list(RUNS)}", file=sys.stderr)
        return 2
    path = Path(args.file)
    try:
        old = load_golden(path)
    except ValueError as exc:
        if not args.update:
            print(f"aphi golden: {exc}", file=sys.stderr)
            return 2
        print(f"aphi golden: {exc}; writing a new one", file=sys.stderr)
        old = {}
    new, failed = dict(old), []
    for name in names:
        t0 = time.perf_counter()
        got = pick(run_golden(name))
        rows = compare(got, old.get(name, {}))
        failed += [(name, r["key"]) for r in rows if not r["ok"]]
        print("\n".join(table(f"{name} ({time.perf_counter() - t0:.1f} s)", rows, stored=name in old)))
        new[name] = got
    if args.update:
        payload = {"metrics_version": METRICS_VERSION, "seed": GOLDEN_SEED,
                   "runs": {n: new[n] for n in RUNS if n in new}}
        path.write_text(json.dumps(payload, indent=2) + "\n")
        print(f"aphi golden: wrote {path} ({len(names)} runs updated, {len(failed)} values changed beyond "
              f"their tolerance)")
        return 0
    print(f"aphi golden: {len(names)} runs, {len(failed)} regressions"
          + (": " + ", ".join(f"{n}.{k}" for n, k in failed) if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
