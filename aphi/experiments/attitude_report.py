"""``python -m aphi.experiments.attitude_report EULER_DIR QUATERNION_DIR [EULER_DIR QUATERNION_DIR ...]``:
a campaign flown with ``nmpc.attitude: quaternion`` against the same campaign with Euler angles
(issue 14).

Per run present in both (``runs/<scenario>/metrics.json``): losses, solver failures, the force
RMSE (hybrid: force_rmse_N against the force reference; cascaded and impedance:
normal_force_rmse_N against the desired compliance's force) and its ratio quaternion / Euler,
the largest attitude error and the slide's final error.  ``--tolerance`` (default 0.05) marks
the runs whose RMSE ratio leaves 1 +- tolerance or whose losses differ.

More pairs of folders (the same two campaigns at other noise seeds, ``aphi campaign --seed S``)
add the seed ensemble: per run present in every pair, each attitude's RMSE over the seeds (mean,
least, largest) and losses (mean, least, largest), the ratio of the mean RMSEs and how many seeds
match one by one.  A run whose Euler flight is itself this sensitive (the 10 N pushes near the
edge of what the controller holds) cannot match seed by seed whatever the attitude does; the
ensemble says whether the quaternion option changes the closed loop's behaviour.  Its criterion:
the mean RMSEs within the tolerance and the mean losses within one loss of each other.  The exit
status follows the ensemble when there is one, else the single pair.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ENSEMBLE_LOSS_SLACK = 1.0
"""Mean losses per run (over the seeds) may differ by this much in the ensemble criterion."""


def _rmse(m: dict) -> float | None:
    c = m["contact"]
    return c["force_rmse_N"] if c.get("force_rmse_N") is not None else c.get("normal_force_rmse_N")


def compare(euler: dict, quat: dict, tolerance: float) -> dict:
    """The comparison row of one run's two metrics.json objects."""
    re_, rq = _rmse(euler), _rmse(quat)
    ratio = None if not re_ or rq is None else rq / re_
    le, lq = euler["contact"]["losses"], quat["contact"]["losses"]
    ok = le == lq and (ratio is None or abs(ratio - 1.0) <= tolerance)
    return {"run": euler["scenario"], "losses_euler": le, "losses_quaternion": lq,
            "failures_euler": euler["solver_failures"], "failures_quaternion": quat["solver_failures"],
            "rmse_euler_N": re_, "rmse_quaternion_N": rq, "rmse_ratio": ratio,
            "attitude_max_euler_deg": euler["tracking"]["attitude_max_deg"],
            "attitude_max_quaternion_deg": quat["tracking"]["attitude_max_deg"],
            "slide_final_euler_m": euler["tracking"]["slide_final_error_m"],
            "slide_final_quaternion_m": quat["tracking"]["slide_final_error_m"], "within": ok}


def compare_dirs(euler_dir: Path, quaternion_dir: Path, tolerance: float) -> list[dict]:
    """:func:`compare` of every run present in both campaign folders, in name order."""
    for d in (euler_dir, quaternion_dir):
        if not (d / "runs").is_dir():
            raise SystemExit(f"attitude_report: {d} has no runs/ folder (expected an `aphi campaign --out` folder)")
    rows = []
    for d in sorted((quaternion_dir / "runs").iterdir()):
        e, q = euler_dir / "runs" / d.name / "metrics.json", d / "metrics.json"
        if e.is_file() and q.is_file():
            rows.append(compare(json.loads(e.read_text()), json.loads(q.read_text()), tolerance))
    return rows


def _spread(values: list[float]) -> dict:
    return {"mean": math.fsum(values) / len(values), "min": min(values), "max": max(values)}


def ensemble(per_seed: list[list[dict]], tolerance: float) -> list[dict]:
    """Per run present in every seed's comparison: the seeds' spread of each attitude (above)."""
    by_run = [{r["run"]: r for r in rows} for rows in per_seed]
    names = [n for n in by_run[0] if all(n in b for b in by_run[1:])]
    out = []
    for name in names:
        rows = [b[name] for b in by_run]
        if any(r["rmse_euler_N"] is None or r["rmse_quaternion_N"] is None for r in rows):
            continue
        re_ = _spread([r["rmse_euler_N"] for r in rows])
        rq = _spread([r["rmse_quaternion_N"] for r in rows])
        le = _spread([float(r["losses_euler"]) for r in rows])
        lq = _spread([float(r["losses_quaternion"]) for r in rows])
        ratio = rq["mean"] / re_["mean"] if re_["mean"] else None
        ok = (ratio is not None and abs(ratio - 1.0) <= tolerance
              and abs(lq["mean"] - le["mean"]) <= ENSEMBLE_LOSS_SLACK)
        out.append({"run": name, "seeds": len(rows), "rmse_euler_N": re_, "rmse_quaternion_N": rq,
                    "mean_rmse_ratio": ratio, "losses_euler": le, "losses_quaternion": lq,
                    "seeds_within": sum(r["within"] for r in rows), "within": ok})
    return out


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.4f}" if isinstance(v, float) else str(v)


def _spread_fmt(s: dict) -> str:
    return f"{s['mean']:.3f} [{s['min']:.3f}, {s['max']:.3f}]"


def print_pair(rows: list[dict]) -> None:
    cols = list(rows[0]) if rows else []
    print("  ".join(f"{c:>16}" for c in cols))
    for r in rows:
        print("  ".join(f"{_fmt(r[c]):>16}" for c in cols))
    print(f"{sum(r['within'] for r in rows)}/{len(rows)} runs within the tolerance and with the same losses")


def print_ensemble(rows: list[dict]) -> None:
    print(f"\nseed ensemble: mean [least, largest] over the seeds; criterion: mean RMSEs within the "
          f"tolerance, mean losses within {ENSEMBLE_LOSS_SLACK:g}")
    head = ["run", "seeds", "rmse euler N", "rmse quaternion N", "ratio", "losses euler", "losses quaternion",
            "seeds within", "within"]
    print(f"{head[0]:<28} {head[1]:>5} {head[2]:>24} {head[3]:>24} {head[4]:>6} {head[5]:>24} {head[6]:>24} "
          f"{head[7]:>12} {head[8]:>6}")
    for r in rows:
        print(f"{r['run']:<28} {r['seeds']:>5} {_spread_fmt(r['rmse_euler_N']):>24} "
              f"{_spread_fmt(r['rmse_quaternion_N']):>24} {_fmt(r['mean_rmse_ratio']):>6} "
              f"{_spread_fmt(r['losses_euler']):>24} {_spread_fmt(r['losses_quaternion']):>24} "
              f"{r['seeds_within']:>12} {str(r['within']):>6}")
    print(f"{sum(r['within'] for r in rows)}/{len(rows)} runs match over the seeds")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m aphi.experiments.attitude_report", description=__doc__.splitlines()[0])
    ap.add_argument("dirs", type=Path, nargs="+", metavar="EULER_DIR QUATERNION_DIR",
                    help="campaign folders in pairs, Euler first; more pairs: the same campaigns at other seeds")
    ap.add_argument("--tolerance", type=float, default=0.05, help="allowed |RMSE ratio - 1| (default 0.05)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    if len(args.dirs) % 2:
        ap.error(f"expected folders in pairs (EULER_DIR QUATERNION_DIR ...), got {len(args.dirs)}")
    if not (0.0 <= args.tolerance < 1.0):
        ap.error(f"--tolerance {args.tolerance}: expected 0 <= tolerance < 1")
    pairs = list(zip(args.dirs[0::2], args.dirs[1::2]))
    per_seed = [compare_dirs(e, q, args.tolerance) for e, q in pairs]
    print_pair(per_seed[0])
    doc: object = per_seed[0]
    if len(pairs) > 1:
        rows = ensemble(per_seed, args.tolerance)
        print_ensemble(rows)
        doc = {"pairs": [[str(e), str(q)] for e, q in pairs], "per_seed": per_seed, "ensemble": rows}
        ok = all(r["within"] for r in rows)
    else:
        ok = all(r["within"] for r in per_seed[0])
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
