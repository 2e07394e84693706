"""``aphi campaign [--jobs N] [--out DIR] [--truth] [--scenarios A,B,...]``.

Runs every scenario in-process, in parallel (multiprocessing, spawn: each worker builds its own
controller; the compiled solver code in ~/.cache/aphi is shared), with a progress bar, and
writes into DIR (default out/campaign):

- runs/<scenario>/{metrics.json, series.npz, figures/*.png}: each run as ``aphi run`` does;
- summary.json: the list of the metrics objects; summary.md: one table (controller x task x
  wall, then the variants) with the key metrics, and the issue's targets with pass/fail;
- targets.json: the targets evaluated;
- fig4_3_solve_times.png (Fig. 4.3) and fig4_4_horizon.png (Fig. 4.4).
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

from aphi.experiments.results import write_json
from aphi.scenario import list_scenarios, load_scenario

MAIN_ORDER = [f"{c}_{t}_{w}" for c in ("cascaded", "impedance", "hybrid") for t in ("push", "slide")
              for w in ("low", "high")]
VARIANTS = ["hybrid_slide_high_f3", "hybrid_slide_high_f2", "hybrid_slide_high_constrained", "hybrid_push_f10_n10",
            "hybrid_push_f10_n10_tst005", "hybrid_push_f10_n5", "hybrid_push_f10_n15"]
CAMPAIGN_BUDGET_S = 300.0
RTF_TARGET = 5.0


def _worker(job):
    name, out_dir, seed, truth = job
    from aphi.experiments.run import run_inprocess

    scenario = load_scenario(name)
    t0 = time.perf_counter()
    try:
        m = run_inprocess(scenario, Path(out_dir) / "runs" / name, seed, truth=truth, progress=False)
        return name, m, None, time.perf_counter() - t0
    except Exception as exc:  # noqa: BLE001 - reported per run, the campaign goes on
        return name, None, f"{type(exc).__name__}: {exc}", time.perf_counter() - t0


def _order(names: list[str]) -> list[str]:
    known = [n for n in MAIN_ORDER + VARIANTS if n in names]
    return known + sorted(n for n in names if n not in known)


def _cost(name: str) -> float:
    """Rough relative cost for scheduling the longest runs first."""
    s = load_scenario(name)
    return s.duration_s * (s.N or 10) / (s.T_st or 0.1) * 0.1


def _fmt(x, spec="{:.2f}"):
    return "-" if x is None else spec.format(x)


def evaluate_targets(by_name: dict, campaign_wall_s: float | None) -> list[dict]:
    """The issue-5 targets, each {target, scenario, value, limit, pass}."""
    rows = []

    def add(target, scen, value, limit, ok):
        rows.append({"target": target, "scenario": scen, "value": value, "limit": limit,
                     "pass": None if ok is None else bool(ok)})

    def get(name):
        return by_name.get(name)

    for w in ("low", "high"):
        n = f"hybrid_push_{w}"
        m = get(n)
        if m:
            c = m["contact"]
            ss = c["force_ss_error_N"]
            add("hybrid push |force_ss_error_N| <= 0.1", n, ss, 0.1, ss is not None and abs(ss) <= 0.1)
            ov = c["force_overshoot_N"]
            add("hybrid push force_overshoot_N <= 1.5", n, ov, 1.5, ov is not None and ov <= 1.5)
            add("hybrid push 0 losses", n, c["losses"], 0, c["losses"] == 0)
    for w, lim in (("low", 0.3), ("high", 0.8)):
        n = f"hybrid_slide_{w}"
        m = get(n)
        if m:
            c, tr = m["contact"], m["tracking"]
            r = c["force_rmse_N"]
            add(f"hybrid slide ({w}) force_rmse_N <= {lim}", n, r, lim, r is not None and r <= lim)
            add("hybrid slide 0 losses", n, c["losses"], 0, c["losses"] == 0)
            e = tr["slide_final_error_m"]
            add("hybrid slide slide_final_error_m <= 0.05", n, e, 0.05, e is not None and e <= 0.05)
    for ctrl in ("cascaded", "impedance"):
        for t in ("push", "slide"):
            for w in ("low", "high"):
                n = f"{ctrl}_{t}_{w}"
                m = get(n)
                if m:
                    add(f"{ctrl} 0 losses", n, m["contact"]["losses"], 0, m["contact"]["losses"] == 0)
    n = "hybrid_slide_high_constrained"
    m = get(n)
    if m:
        cons = m["constraints"]
        v = max(cons["thrust_violation_max_N"], cons["thrust_rate_violation_max_Nps"])
        add("constrained: no bound violation", n, v, 0.0, v == 0.0)
        a = m["tracking"]["attitude_max_deg"]
        add("constrained: attitude_max_deg <= 5", n, a, 5.0, a <= 5.0)
        c = m["contact"]
        add("constrained: force shortfall reported (push / slide, N)", n,
            [c.get("force_shortfall_push_N"), c.get("force_shortfall_slide_N")], None, None)
    for n, m in by_name.items():
        cons = m["constraints"]
        add("every run: thrust violation 0", n, cons["thrust_violation_max_N"], 0.0, cons["thrust_violation_max_N"] == 0)
        add("every run: thrust-rate violation 0", n, cons["thrust_rate_violation_max_Nps"], 0.0,
            cons["thrust_rate_violation_max_Nps"] == 0)
        if m["controller"] == "hybrid" and m["nmpc"]["N"] == 10:
            add("hybrid N = 10: 0 deadline misses in-process", n, m["deadline_misses"], 0, m["deadline_misses"] == 0)
        rtf = m["realtime_factor"]
        add(f"in-process >= {RTF_TARGET:g}x real time", n, rtf, RTF_TARGET, rtf is not None and rtf >= RTF_TARGET)
    if campaign_wall_s is not None:
        add(f"campaign (--jobs 2) under {CAMPAIGN_BUDGET_S:g} s", "campaign", campaign_wall_s, CAMPAIGN_BUDGET_S,
            campaign_wall_s < CAMPAIGN_BUDGET_S)
    return rows


def summary_markdown(metrics: list[dict], targets: list[dict], wall_s: float | None, jobs: int) -> str:
    head = ("| scenario | controller | task | wall | first contact (s) | losses | mean f_n (N) | force RMSE (N) "
            "| f ss err (N) | overshoot (N) | impact peak (N) | slide final err (m) | pos RMSE (m) | att max (deg) "
            "| solve median / p99 / max (ms) | deadline misses | solver failures | thrust / rate viol. | RTF |")
    sep = "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"
    lines = ["# Campaign summary", ""]
    if metrics:
        fb = sorted({m.get("feedback", "?") for m in metrics})
        timing = (f"campaign wall time {wall_s:.0f} s with --jobs {jobs}" if wall_s is not None
                  else "re-summarised from stored runs")
        lines.append(f"{len(metrics)} runs, in-process, {'/'.join(fb)} feedback, seed "
                     f"{sorted({m['seed'] for m in metrics})}; {timing}.")
        lines.append("")
    lines += [head, sep]
    for m in metrics:
        c, tr, st, cons = m["contact"], m["tracking"], m["solve_time_ms"], m["constraints"]
        lines.append(
            f"| {m['scenario']} | {m['controller']} | {m['task']} | {m['wall']} | {_fmt(c['first_contact_s'])} "
            f"| {c['losses']} | {_fmt(c['mean_normal_force_N'])} | {_fmt(c['force_rmse_N'], '{:.3f}')} "
            f"| {_fmt(c['force_ss_error_N'], '{:.3f}')} | {_fmt(c['force_overshoot_N'], '{:.2f}')} "
            f"| {_fmt(c.get('impact_peak_N'), '{:.1f}')} | {_fmt(tr['slide_final_error_m'], '{:.3f}')} "
            f"| {_fmt(tr['position_rmse_m'], '{:.3f}')} | {_fmt(tr['attitude_max_deg'])} "
            f"| {_fmt(st['median'])} / {_fmt(st['p99'])} / {_fmt(st['max'], '{:.1f}')} | {m['deadline_misses']} "
            f"| {m['solver_failures']} | {cons['thrust_violation_max_N']:.2g} / "
            f"{cons['thrust_rate_violation_max_Nps']:.2g} | {_fmt(m['realtime_factor'], '{:.1f}')} |")
    lines += ["", "f_n = -f_c,y (N, ground truth).  Force errors only for the hybrid controller (the others have no "
              "force reference).  Overshoot: from 50 ms into the first contact spell of >= 0.2 s (the collision "
              "impulse of the first touch and bounces left out); impact peak: largest f_n in the first 0.5 s "
              "after first contact.  Solve times and real-time factors depend on the machine's load.  Definitions: aphi/experiments/metrics.py.",
              "", "## Targets (issue 5)", "", "| target | scenario | value | limit | result |", "|---|---|---|---|---|"]
    for r in targets:
        v = r["value"]
        vs = ("[" + ", ".join(_fmt(x, "{:.3g}") for x in v) + "]") if isinstance(v, list) else (
            _fmt(v, "{:.3g}") if isinstance(v, float) else str(v))
        res = "reported" if r["pass"] is None else ("pass" if r["pass"] else "**FAIL**")
        lines.append(f"| {r['target']} | {r['scenario']} | {vs} | {'-' if r['limit'] is None else r['limit']} "
                     f"| {res} |")
    return "\n".join(lines) + "\n"


def campaign_figures(out: Path, names: list[str], T_s_ms: float) -> list[Path]:
    """Fig. 4.3 box plots and the Fig. 4.4 panels from the saved series."""
    from aphi.experiments.figures import RunSeries, plot_horizon_study, plot_solve_times

    def series(name):
        p = out / "runs" / name / "series.npz"
        return RunSeries.load(p) if p.is_file() else None

    paths = []
    samples = {}
    for n in MAIN_ORDER:
        s = series(n) if n in names else None
        if s is None:
            continue
        ctrl, task, _ = n.split("_")
        samples.setdefault((ctrl, task), []).append(s.t_solve_ms)
    if samples:
        import numpy as np

        merged = {k: np.concatenate(v) for k, v in samples.items()}
        p = out / "fig4_3_solve_times.png"
        plot_solve_times(merged, p, T_s_ms=T_s_ms)
        paths.append(p)
    a = {lab: series(n) for lab, n in ((r"$T_{st}$ = 0.05 s", "hybrid_push_f10_n10_tst005"),
                                       (r"$T_{st}$ = 0.1 s", "hybrid_push_f10_n10")) if n in names}
    b = {lab: series(n) for lab, n in (("N = 5", "hybrid_push_f10_n5"), ("N = 10", "hybrid_push_f10_n10"),
                                       ("N = 15", "hybrid_push_f10_n15")) if n in names}
    a = {k: v for k, v in a.items() if v is not None}
    b = {k: v for k, v in b.items() if v is not None}
    if a or b:
        p = out / "fig4_4_horizon.png"
        plot_horizon_study(a, b, p, t_window=(10.5, 20.0))
        paths.append(p)
    return paths


def parse_args(argv):
    p = argparse.ArgumentParser(prog="aphi campaign", description="Run every scenario in-process and summarise.")
    p.add_argument("--jobs", type=int, default=2, help="parallel worker processes (default 2)")
    p.add_argument("--out", default="out/campaign", help="output folder (default out/campaign)")
    p.add_argument("--seed", type=int, help="noise seed for every run (default: each scenario's)")
    p.add_argument("--truth", action="store_true", help="ground-truth feedback instead of pom's estimate")
    p.add_argument("--scenarios", help="comma-separated subset (default: all)")
    p.add_argument("--reuse", action="store_true",
                   help="keep runs whose runs/<name>/metrics.json exists (re-summarise without re-running them)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    valid = list_scenarios()
    names = valid if not args.scenarios else [n.strip() for n in args.scenarios.split(",") if n.strip()]
    unknown = [n for n in names if n not in valid]
    if unknown:
        print(f"aphi campaign: unknown scenario(s) {unknown}; valid: {valid}", file=sys.stderr)
        return 2
    out = Path(args.out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    results, errors = {}, {}
    if args.reuse:
        for n in names:
            mp_ = out / "runs" / n / "metrics.json"
            if mp_.is_file():
                results[n] = json.loads(mp_.read_text())
    todo = [n for n in names if n not in results]
    jobs = [(n, str(out), args.seed, args.truth) for n in sorted(todo, key=_cost, reverse=True)]
    n_jobs = max(1, min(args.jobs, len(jobs))) if jobs else 0
    t0 = time.perf_counter()
    bar_w = 24

    def show(done, last):
        el = time.perf_counter() - t0
        k = int(round(bar_w * done / max(len(jobs), 1)))
        sys.stderr.write(f"\rcampaign [{'#' * k}{'.' * (bar_w - k)}] {done}/{len(jobs)} runs  {el:5.0f} s  {last:<48}")
        sys.stderr.flush()

    if jobs:
        show(0, "")
        ctx = mp.get_context("spawn")
        with ctx.Pool(n_jobs) as pool:
            it = pool.imap_unordered(_worker, jobs, chunksize=1)
            done, last = 0, ""
            while done < len(jobs):
                try:
                    name, m, err, _ = it.next(timeout=1.0)
                except mp.TimeoutError:
                    show(done, last)  # keep the elapsed time ticking
                    continue
                done += 1
                if err is None:
                    results[name] = m
                    last = f"{name} {m['realtime_factor']:.1f}x"
                else:
                    errors[name] = err
                    last = f"{name} FAILED"
                show(done, last)
    wall = time.perf_counter() - t0
    sys.stderr.write("\n")
    ordered = [results[n] for n in _order(list(results))]
    by_name = {m["scenario"]: m for m in ordered}
    full = set(names) == set(valid)
    timed = full and args.jobs == 2 and not args.reuse
    targets = evaluate_targets(by_name, wall if timed else None)
    write_json(ordered, out / "summary.json")
    write_json(targets, out / "targets.json")
    T_s_ms = ordered[0]["nmpc"]["T_s"] * 1e3 if ordered else 4.0
    figs = campaign_figures(out, list(results), T_s_ms)
    md = summary_markdown(ordered, targets, wall if not args.reuse else None, n_jobs)
    if errors:
        md += "\n## Failed runs\n\n" + "".join(f"- {n}: {e}\n" for n, e in errors.items())
    (out / "summary.md").write_text(md)
    print(f"campaign: {len(results)} of {len(jobs)} runs in {wall:.0f} s (--jobs {n_jobs})")
    print(f"wrote {out / 'summary.json'}, {out / 'summary.md'}, {out / 'targets.json'}")
    for p in figs:
        print(f"wrote {p}")
    failed = [r for r in targets if r["pass"] is False]
    print(f"targets: {sum(1 for r in targets if r['pass'])} pass, {len(failed)} fail")
    for n, e in errors.items():
        print(f"run {n} failed: {e}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
