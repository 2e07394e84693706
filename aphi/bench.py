"""``aphi bench``: NMPC step-time distribution, direct HPIPM vs casadi.conic, in one run.

For each controller and N it runs a closed-loop push (start 0.1 m from the low wall, approach
at <= 0.05 m/s, push at -4 N) against the MuJoCo core with ground-truth feedback for at least
``--steps`` control steps, and reports the distribution of the controller step time: mean,
median, p99, max, steps over T_s, the first-call time and the split into linearisation, QP and
the rest (median of t_solve - t_lin - t_qp per step: the glue around the two compiled calls).
``--attitudes euler,quaternion`` runs every case with both attitude representations
(``nmpc.attitude``) and prints each quaternion case against its Euler twin.
``--options off,contact,friction,interaction,all`` runs every impedance / hybrid case also with
option sets of issue 13 on (:data:`OPTION_SETS`: ``contact`` = the contact prediction and the
impact model, items 1-2; ``friction`` = the friction prediction with the online mu estimate and the
soft interaction constraints on the normal force and the tilt, items 3-4; ``interaction`` = both;
``all`` = ``interaction`` plus the intent friction with its attitude reference, the held contact
force and the impedance's touch push) and prints each against its options-off twin of the same run;
``--observer off,on`` every case without and with the disturbance observer
(``nmpc.disturbance_observer``: its update and the longer stage parameters are inside the step
time), each "on" against its "off" twin.
``aphi bench --graph ...``: the node graph's CPU per simulated second instead (aphi/tools/bench_graph.py, routed by aphi.cli).
Paths: ``direct`` (HPIPM through the C extension, the fused C RTI step), ``numpy`` (the same
QP solver with the numpy glue, ``fused=False``) and ``conic`` (casadi.conic).  Speed-ups are
ratios inside one run (the machine is shared and noisy: compare ratios).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np

from aphi_control.core.controllers import make_controller
from aphi_control.core.nmpc_config import load_admittance, load_nmpc
from aphi_base.params import load_robot, load_sensors, load_world
from aphi_base.trajectory import Waypoint, WaypointTrajectory
from aphi.harness import ClosedLoop


#: ``--paths`` value -> (QP solver kind, ``fused`` of the controller).
PATHS = {"direct": ("direct", None), "numpy": ("direct", False), "conic": ("conic", None)}


#: ``--options friction``: the NmpcParams changes (issue 13 items 3-4 on).
PREDICTIVE_OPTIONS = {"friction_prediction": True, "friction_estimation": True}
PREDICTIVE_INTERACTION = {"enabled": True, "normal_force_min_n": 1.0, "normal_force_max_n": 8.0, "tilt_max_deg": 20.0}


def push_trajectory(duration_s: float) -> WaypointTrajectory:
    wps = [Waypoint(0.0, (0.0, 2.4, 1.5)), Waypoint(1.0, (0.0, 2.4, 1.5)), Waypoint(5.0, (0.0, 2.49, 1.5)),
           Waypoint(9.0, (0.0, 2.55, 1.5)), Waypoint(max(duration_s, 10.0), (0.0, 2.55, 1.5))]
    return WaypointTrajectory(wps, force_steps=[(0.0, (0.0, -4.0, 0.0))])


#: Controllers that have the issue-13 options.
INTERACTION_CONTROLLERS = ("hybrid", "impedance")


def _contact_on(nmpc):
    """Items 1-2: the contact prediction and the identified impact model."""
    return nmpc.with_overrides(contact_model=dataclasses.replace(nmpc.contact_model, prediction=True,
                                                                 impact_model="spring_damper"))


def _friction_on(nmpc):
    """Items 3-4: friction in the prediction with the online mu, the soft interaction constraints."""
    ic = dataclasses.replace(nmpc.interaction, **PREDICTIVE_INTERACTION)
    return nmpc.with_overrides(interaction=ic, **PREDICTIVE_OPTIONS)


#: ``--options all``: the impedance's least setpoint push in contact mode (N; its *_predictive scenarios').
TOUCH_PUSH_N = 1.0


def _every_option_on(nmpc):
    """``all``: every issue-13 option the controller has, on top of ``interaction``: the intent friction
    with the attitude reference (friction_attitude.py), the held contact force (held_force.py) and, for
    the impedance, the touch push.  On the bench's push the reference moves along the normal only, so the
    intent is the tangential position error / tau (mm/s), its kinetic friction about zero, and the
    attitude delta stays 0 (the level balance of the 4 N push fits the rotors; each step's update
    stops at its first check): the step time holds their per-step work, not a slide's tilt
    (hybrid_slide_high_predictive: friction_attitude.py's update there costs the same order)."""
    cm = dataclasses.replace(nmpc.contact_model, held_force=True,
                             touch_push_n=TOUCH_PUSH_N if nmpc.controller == "impedance" else 0.0)
    return nmpc.with_overrides(friction_direction="intent", friction_attitude_reference=True, contact_model=cm)


#: ``--options`` name -> the NmpcParams changes it makes (impedance and hybrid only).
OPTION_SETS = {
    "off": (),
    "contact": (_contact_on,),
    "friction": (_friction_on,),
    "interaction": (_contact_on, _friction_on),
    "all": (_contact_on, _friction_on, _every_option_on),
}


def with_options(nmpc, options: str):
    """``nmpc`` with the ``--options`` set applied ('off', or a controller without them: unchanged)."""
    if nmpc.controller not in INTERACTION_CONTROLLERS:
        return nmpc
    for apply in OPTION_SETS[options]:
        nmpc = apply(nmpc)
    return nmpc


def bench_one(controller: str, N: int, path: str, steps: int, seed: int = 0, attitude: str = "euler",
              options: str = "off", observer: bool = False) -> dict:
    """One (controller, N, path, attitude, options, observer) case: returns the result row of ``--json``."""
    from aphi_sim.core.simulator import Simulator

    robot, sensors, world = load_robot(), load_sensors().noiseless(), load_world(wall="low")
    nmpc = load_nmpc(controller=controller).with_overrides(N=N, attitude=attitude, disturbance_observer=observer)
    nmpc = with_options(nmpc, options)
    t0 = time.perf_counter()
    qp_solver, fused = PATHS[path]
    ctl = make_controller(robot, nmpc, load_admittance(), qp_solver=qp_solver, fused=fused,
                          R_S=world.wall.R_world_surface, surface_mu=world.wall.friction,
                          surface_point_m=world.wall.point_m)
    t_build = time.perf_counter() - t0
    sim = Simulator(robot, world, sensors, seed=seed)
    sim.reset(p_world_ee=(0.0, 2.4, 1.5))
    duration = steps * nmpc.T_s
    loop = ClosedLoop(robot, world, sensors, ctl, push_trajectory(duration), T_s=nmpc.T_s, N=N, T_st=nmpc.T_st,
                      simulator=sim)
    log = loop.run(duration)
    t = log.t_solve_ms
    name, blas = ctl.qp_info
    return {
        "controller": controller, "N": N, "path": path, "attitude": attitude, "options": options,
        "observer": observer, "blas": blas, "qp_solver": name, "steps": int(t.size),
        "mean_ms": float(np.mean(t)), "median_ms": float(np.median(t)), "p99_ms": float(np.percentile(t, 99)),
        "p10_ms": float(np.percentile(t, 10)),
        "max_ms": float(np.max(t)), "over_budget": int(np.sum(t > nmpc.T_s * 1e3)),
        "first_call_ms": float(t[0]), "lin_median_ms": float(np.median(log.t_lin_ms)),
        "qp_median_ms": float(np.median(log.t_qp_ms)),
        "rest_median_ms": float(np.median(t - log.t_lin_ms - log.t_qp_ms)),
        "qp_iter_median": float(np.median(log.qp_iterations)),
        "qp_failures": int(log.counters.get("qp_failures", 0)), "build_s": t_build,
        "realtime_factor": duration / log.wall_time_s,
    }


def table(rows: list[dict]) -> str:
    head = (f"{'controller':<10} {'N':>3} {'path':<6} {'att':<5} {'blas':<7} {'steps':>6} {'mean':>7} {'median':>7} "
            f"{'p99':>7} {'max':>7} {'>T_s':>5} {'first':>7} {'lin':>6} {'qp':>6} {'rest':>6} {'iter':>4}")
    lines = [head, "-" * len(head)]
    for r in rows:
        opt = ("" if r.get("options", "off") == "off" else "+" + r["options"][:2]) + ("+do" if r.get("observer") else "")
        lines.append(f"{r['controller'] + opt:<10} {r['N']:>3} {r['path']:<6} {r['attitude'][:4]:<5} {r['blas']:<7} {r['steps']:>6} "
                     f"{r['mean_ms']:7.3f} {r['median_ms']:7.3f} {r['p99_ms']:7.3f} {r['max_ms']:7.2f} "
                     f"{r['over_budget']:>5} {r['first_call_ms']:7.2f} {r['lin_median_ms']:6.3f} "
                     f"{r['qp_median_ms']:6.3f} {r['rest_median_ms']:6.3f} {r['qp_iter_median']:4.0f}")
    lines.append("times in ms per controller step (T_s = 4 ms); '>T_s' = steps over budget; "
                 "rest = step - lin - qp (median); controller +co / +fr / +in / +al: issue-13 options on, +do: disturbance observer on")
    speedups = []
    for r in rows:
        if r["path"] != "direct":
            continue
        for c in rows:
            if (c["path"] != "direct" and c["controller"] == r["controller"] and c["N"] == r["N"]
                    and c["attitude"] == r["attitude"] and c.get("options") == r.get("options")):
                speedups.append(f"  {r['controller']} N={r['N']} {r['attitude']}: direct is "
                                f"{c['median_ms'] / r['median_ms']:.2f}x faster than {c['path']} (median)")
    if speedups:
        lines += ["", "speed-up (same run):"] + speedups
    twins = [f"  {q['controller']} N={q['N']} {q['path']}: quaternion / euler = {q['median_ms'] / e['median_ms']:.2f}x "
             f"(median), {q['p99_ms'] / e['p99_ms']:.2f}x (p99)"
             for q in rows if q["attitude"] == "quaternion" for e in rows
             if e["attitude"] == "euler" and (e["controller"], e["N"], e["path"]) == (q["controller"], q["N"], q["path"])]
    if twins:
        lines += ["", "quaternion against its Euler twin (same run):"] + twins
    key = lambda r: (r["controller"], r["N"], r["path"], r["attitude"])  # noqa: E731
    on = [f"  {o['controller']} N={o['N']} {o['path']} {o['attitude']} options {o['options']}: median "
          f"{o['median_ms']:.3f} ms, p99 {o['p99_ms']:.3f} ms; off {f['median_ms']:.3f} / {f['p99_ms']:.3f} ms; "
          f"on / off = {o['median_ms'] / f['median_ms']:.2f}x (median), {o['p99_ms'] / f['p99_ms']:.2f}x (p99)"
          for o in rows if o.get("options", "off") != "off" for f in rows
          if f.get("options", "off") == "off" and key(f) == key(o) and f.get("observer") == o.get("observer")]
    if on:
        lines += ["", "issue-13 options against off (same run; contact = items 1-2, friction = items 3-4, "
                      "interaction = both, all = every option):"] + on
    dob = [f"  {o['controller']} N={o['N']} {o['path']} {o['attitude']}: observer on / off = "
           f"{o['median_ms'] / f['median_ms']:.3f}x (median {o['median_ms']:.3f} / {f['median_ms']:.3f} ms), "
           f"{o['p99_ms'] / f['p99_ms']:.2f}x (p99)"
           for o in rows if o.get("observer") for f in rows if not f.get("observer") and key(f) == key(o)
           and f.get("options", "off") == o.get("options", "off")]
    if dob:
        lines += ["", "disturbance observer on against off (same run):"] + dob
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--graph" in argv:  # aphi.cli sends ``aphi bench --graph`` to aphi/tools/bench_graph.py
        print("aphi bench: --graph is the node graph's benchmark: run it as `aphi bench --graph ...` "
              "(python -m aphi.cli bench --graph, module aphi.tools.bench_graph)", file=sys.stderr)
        return 2
    ap = argparse.ArgumentParser(prog="aphi bench", description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default="cascaded,impedance,hybrid,admittance")
    ap.add_argument("--N", default="5,10,20,40", help="comma-separated horizons")
    ap.add_argument("--paths", default="direct,conic", help=f"comma-separated, of {', '.join(PATHS)}")
    ap.add_argument("--attitudes", default="euler", help="comma-separated, of euler, quaternion (nmpc.attitude)")
    ap.add_argument("--options", default="off",
                    help=f"comma-separated, of {', '.join(OPTION_SETS)} (issue 13 option sets; impedance, hybrid)")
    ap.add_argument("--observer", default="off", help="comma-separated, of off, on (nmpc.disturbance_observer)")
    ap.add_argument("--steps", type=int, default=2000, help="control steps per case (>= 2000 for the report)")
    ap.add_argument("--json", metavar="FILE", help="write {'results': [...]} to FILE")
    args = ap.parse_args(argv)
    for flag, value, known in (("--paths", args.paths, PATHS), ("--attitudes", args.attitudes, ("euler", "quaternion")),
                               ("--options", args.options, OPTION_SETS), ("--observer", args.observer, ("off", "on"))):
        bad = sorted(set(value.split(",")) - set(known))
        if bad:
            ap.error(f"{flag}: unknown {', '.join(bad)} (known: {', '.join(known)})")
    rows = []
    for controller in args.controllers.split(","):
        for N in (int(n) for n in args.N.split(",")):
            for path in args.paths.split(","):
                for att in args.attitudes.split(","):
                    for opt in args.options.split(","):
                        if opt != "off" and controller not in INTERACTION_CONTROLLERS:
                            continue
                        for obs in args.observer.split(","):
                            print(f"aphi bench: {controller} N={N} {path} {att} options {opt} observer {obs} ...",
                                  file=sys.stderr, flush=True)
                            rows.append(bench_one(controller, N, path, args.steps, attitude=att, options=opt,
                                                  observer=obs == "on"))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"results": rows}, fh, indent=2)
        print(f"aphi bench: wrote {args.json}", file=sys.stderr)
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
