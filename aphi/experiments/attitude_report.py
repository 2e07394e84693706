"""``python -m aphi.experiments.attitude_report EULER_DIR QUATERNION_DIR``: a campaign flown with
``nmpc.attitude: quaternion`` against the same campaign with Euler angles (issue 14).

Per run present in both (``runs/<scenario>/metrics.json``): losses, solver failures, the force
RMSE (hybrid: force_rmse_N against the force reference; cascaded and impedance:
normal_force_rmse_N against the desired compliance's force) and its ratio quaternion / Euler,
the largest attitude error and the slide's final error.  ``--tolerance`` (default 0.05) marks
the runs whose RMSE ratio leaves 1 +- tolerance or whose losses differ.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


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


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.4f}" if isinstance(v, float) else str(v)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m aphi.experiments.attitude_report", description=__doc__.splitlines()[0])
    ap.add_argument("euler_dir", type=Path)
    ap.add_argument("quaternion_dir", type=Path)
    ap.add_argument("--tolerance", type=float, default=0.05, help="allowed |RMSE ratio - 1| (default 0.05)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    rows = []
    for d in sorted((args.quaternion_dir / "runs").iterdir()):
        e = args.euler_dir / "runs" / d.name / "metrics.json"
        q = d / "metrics.json"
        if e.is_file() and q.is_file():
            rows.append(compare(json.loads(e.read_text()), json.loads(q.read_text()), args.tolerance))
    cols = list(rows[0]) if rows else []
    print("  ".join(f"{c:>16}" for c in cols))
    for r in rows:
        print("  ".join(f"{_fmt(r[c]):>16}" for c in cols))
    print(f"{sum(r['within'] for r in rows)}/{len(rows)} runs within the tolerance and with the same losses")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0 if all(r["within"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
