"""``aphi campaign [--jobs N] [--out DIR] [--truth] [--scenarios A,B,...] [--reuse] [--no-fail]``.

Runs every scenario in-process, in parallel (multiprocessing, spawn: each worker builds its own
controller; the compiled solver code in ~/.cache/aphi is shared), with a progress bar, and
writes into DIR (default out/campaign):

- runs/<scenario>/{metrics.json, series.npz, figures/*.png}: each run as ``aphi run`` does;
- summary.json: the list of the metrics objects; summary.md: one table (controller x task x
  wall, then the variants) with the key metrics, and the issue's targets with pass/fail;
- targets.json: the targets evaluated;
- fig4_3_solve_times.png (Fig. 4.3) and fig4_4_horizon.png (Fig. 4.4).

The judge (:func:`evaluate_targets`): every requested run gets its targets; a run that failed
or left no metrics fails all of them, and a run that never established contact fails every
contact target.  Exit status: 2 on bad usage or stale ``--reuse`` files (``metrics_version``
other than :data:`~aphi.experiments.metrics.METRICS_VERSION`), 1 if a run failed or a quality
target failed (``--no-fail``: not for targets), else 0.  Speed and timing targets (real-time
factor, deadline misses, campaign wall time) measure the machine and its load as much as the
code, so they are benchmark rows: reported with their verdict, never in the exit status.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

from aphi.experiments import admittance_targets, contact_targets
from aphi.experiments.metrics import LOSS_MIN_DURATION_S, METRICS_VERSION
from aphi.experiments.results import write_json
from aphi_base.errors import ConfigError
from aphi import overrides
from aphi.scenario import SUITES, list_scenarios, load_scenario

MAIN_ORDER = [f"{c}_{t}_{w}" for c in ("cascaded", "impedance", "hybrid") for t in ("push", "slide")
              for w in ("low", "high")]
VARIANTS = ["hybrid_slide_high_f3", "hybrid_slide_high_f2", "hybrid_slide_high_constrained", "hybrid_push_f10_n10",
            "hybrid_push_f10_n10_tst005", "hybrid_push_f10_n5", "hybrid_push_f10_n15"]
#: issue 13 items 3-4: friction in the prediction, interaction constraints (reported, not judged as thesis runs)
PREDICTIVE_FRICTION = ["hybrid_slide_high_predictive", "impedance_slide_high_predictive", "hybrid_push_f10_n10_predictive",
                       "hybrid_push_f10_n10_tst005_predictive", "hybrid_push_f10_n5_predictive",
                       "hybrid_push_f10_n15_predictive"]
VARIANTS = VARIANTS + PREDICTIVE_FRICTION
CAMPAIGN_BUDGET_S = 300.0
RTF_TARGET = 5.0


def _worker(job):
    name, out_dir, seed, truth, flat = job
    from aphi.experiments import robustness
    from aphi.experiments.run import run_inprocess

    scenario_name, flat = robustness.resolve(name, flat)  # a suite's '<case>_dob': the observer on
    overrides.install(flat)  # a spawned worker: the -p overrides of the campaign
    scenario = load_scenario(scenario_name)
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
    from aphi.experiments.robustness import resolve

    s = load_scenario(resolve(name, {})[0])
    return s.duration_s * (s.N or 10) / (s.T_st or 0.1) * 0.1


def _fmt(x, spec="{:.2f}"):
    return "-" if x is None else spec.format(x)


QUALITY, BENCHMARK, REPORT = "quality", "benchmark", "report"
"""Kinds of target: quality targets judge the run and set the exit code; benchmark targets
(real-time factor, deadline misses, campaign wall time) depend on the machine and its load and
are reported with their verdict but never fail the campaign; report rows carry no verdict."""
THESIS_TASKS = MAIN_ORDER + ["hybrid_slide_high_f3", "hybrid_slide_high_f2"]
"""The runs whose contact is judged in full (touchdown, losses, force against its expectation)."""
FORCE_TOLERANCE_REL = 0.10
"""|mean f_n - expected| allowed, relative to the expected force (docs/METRICS.md)."""
BOUND_TOL = 1e-6
"""Bound excesses below this are interior-point round-off (N, N/s; as the guard's count)."""


def _contact_problem(m: dict) -> str | None:
    """Why a run's contact targets cannot pass (None: contact established)."""
    c = m["contact"]
    if c.get("first_contact_s") is None:
        return "no contact: the task has a contact phase but never touched the wall"
    if c.get("contact_established_s") is None:
        return "contact never established (no continuous contact spell of 0.2 s)"
    return None


def _ok(value, test) -> bool:
    return value is not None and bool(test(value))


def _within(a, b, rel) -> bool:
    return a is not None and b is not None and abs(a - b) <= rel * abs(b)


def _bound_specs() -> list:
    return [
        ("bounds before the guard: thrust excess <= 1e-6 N", QUALITY, False,
         lambda m: (m["constraints"].get("thrust_excess_before_guard_max_N"), BOUND_TOL)),
        ("bounds before the guard: thrust-rate excess <= 1e-6 N/s", QUALITY, False,
         lambda m: (m["constraints"].get("thrust_rate_excess_before_guard_max_Nps"), BOUND_TOL)),
        ("output guard never clamped (bound_guard = 0)", QUALITY, False,
         lambda m: (m["constraints"].get("guard_steps"), 0)),
        ("applied thrusts within [thrust_min, gamma_max] (excess <= 1e-6 N)", QUALITY, False,
         lambda m: (m["constraints"].get("thrust_applied_excess_N"), BOUND_TOL)),
    ]


def _contact_specs(name: str) -> list:
    """Touchdown, losses and force against its expectation (every one needs established contact)."""
    specs = [("contact established (first touch, then a contact spell >= 0.2 s)", QUALITY, True,
              lambda m: (m["contact"]["contact_established_s"], None, True))]
    judged = QUALITY if name in THESIS_TASKS else REPORT
    specs += [
        ("touchdown: no out-of-contact spell >= 10 ms after the first touch", judged, True,
         lambda m: (m["contact"]["touchdown_longest_spell_s"], LOSS_MIN_DURATION_S,
                    _ok(m["contact"]["touchdown_longest_spell_s"], lambda v: v < LOSS_MIN_DURATION_S - 1e-9))),
        ("touchdown bounces / time out of contact (s)", REPORT, True,
         lambda m: ([m["contact"]["touchdown_bounces"], m["contact"]["touchdown_out_of_contact_s"]], None)),
        ("0 losses after contact is established", judged, True, lambda m: (m["contact"]["losses"], 0)),
    ]
    if name in THESIS_TASKS:
        specs.append((f"mean f_n within {FORCE_TOLERANCE_REL:.0%} of the expected (N: mean, expected)", QUALITY,
                      True, lambda m: ([m["contact"]["mean_normal_force_N"], m["contact"]["expected_normal_force_N"]],
                                       None, _within(m["contact"]["mean_normal_force_N"],
                                                     m["contact"]["expected_normal_force_N"], FORCE_TOLERANCE_REL))))
    return specs


def _task_specs(name: str) -> list:
    """The issue-5 targets of particular runs (and issue 13's, :mod:`aphi.experiments.contact_targets`)."""
    c = lambda m: m["contact"]  # noqa: E731
    if name in contact_targets.OWN:  # issue 13: contact prediction + impact model
        return contact_targets.specs(name, QUALITY)
    if name in admittance_targets.OWN:  # issue 14: the predictive admittance
        return admittance_targets.specs(name, QUALITY)
    if name in ("hybrid_push_low", "hybrid_push_high"):
        return [("hybrid push |force_ss_error_N| <= 0.1", QUALITY, True,
                 lambda m: (c(m)["force_ss_error_N"], 0.1, _ok(c(m)["force_ss_error_N"], lambda v: abs(v) <= 0.1))),
                ("hybrid push force_overshoot_N (from establishment) <= 1.5", QUALITY, True,
                 lambda m: (c(m)["force_overshoot_N"], 1.5)),
                ("hybrid push overshoot incl. touchdown (N)", REPORT, True,
                 lambda m: (c(m)["force_overshoot_incl_touchdown_N"], None))]
    if name in ("hybrid_slide_low", "hybrid_slide_high"):
        lim = 0.3 if name.endswith("low") else 0.8
        return [(f"hybrid slide ({name.rsplit('_', 1)[1]}) force_rmse_N <= {lim}", QUALITY, True,
                 lambda m: (c(m)["force_rmse_N"], lim)),
                ("hybrid slide slide_final_error_m <= 0.05", QUALITY, True,
                 lambda m: (m["tracking"]["slide_final_error_m"], 0.05))]
    if name == "hybrid_slide_high_constrained":
        return [("constrained: attitude_max_deg <= 5", QUALITY, False, lambda m: (m["tracking"]["attitude_max_deg"], 5.0)),
                ("constrained: force shortfall reported (push / slide, N)", REPORT, True,
                 lambda m: ([c(m)["force_shortfall_push_N"], c(m)["force_shortfall_slide_N"]], None))]
    return []


def _benchmark_specs(m: dict | None) -> list:
    specs = []
    if m is not None and m["controller"] == "hybrid" and m["nmpc"]["N"] == 10:
        specs.append(("hybrid N = 10: 0 deadline misses in-process", BENCHMARK, False, lambda m: (m["deadline_misses"], 0)))
    specs.append((f"in-process >= {RTF_TARGET:g}x real time", BENCHMARK, False,
                  lambda m: (m["realtime_factor"], RTF_TARGET,
                             _ok(m["realtime_factor"], lambda v: v >= RTF_TARGET))))
    return specs


def _judge(spec, name: str, m: dict | None, error: str | None) -> dict:
    """One target row: {target, scenario, value, limit, pass, kind, reason}."""
    label, kind, needs_contact, fn = spec
    row = {"target": label, "scenario": name, "value": None, "limit": None, "kind": kind, "reason": None}
    if m is None:
        row.update({"pass": None if kind == REPORT else False,
                    "reason": f"run failed: {error}" if error else "run missing: no metrics"})
        return row
    problem = _contact_problem(m) if needs_contact else None
    if problem is not None:
        row.update({"pass": None if kind == REPORT else False, "reason": problem})
        return row
    out = fn(m)
    value, limit = out[0], out[1]
    if kind == REPORT:
        ok, limit = None, None
    elif len(out) == 3:
        ok = bool(out[2])
    elif value is None:
        ok, row["reason"] = False, "not recorded"
    else:
        ok = value <= limit
    row.update({"value": value, "limit": limit, "pass": ok})
    return row


def evaluate_targets(by_name: dict, campaign_wall_s: float | None, *, names=None, errors: dict | None = None) -> list[dict]:
    """The targets of issues 5 and 11, one row {target, scenario, value, limit, pass, kind, reason}
    each, for every run of ``names`` (default: those of ``by_name`` and ``errors``).

    A run missing from ``by_name`` (its error in ``errors``) fails every target it would have
    had; a run whose contact was never established fails every contact target.  ``pass`` is None
    for report rows.  Only ``kind == "quality"`` rows count towards the campaign's exit code."""
    errors = dict(errors or {})
    names = list(dict.fromkeys([*by_name, *errors])) if names is None else list(names)
    rows = []
    for name in names:
        m = by_name.get(name)
        specs = _contact_specs(name) + _task_specs(name) + _bound_specs() + _benchmark_specs(m)
        rows += [_judge(spec, name, m, errors.get(name)) for spec in specs]
    if campaign_wall_s is not None:
        rows.append({"target": f"campaign (--jobs 2) under {CAMPAIGN_BUDGET_S:g} s", "scenario": "campaign",
                     "value": campaign_wall_s, "limit": CAMPAIGN_BUDGET_S, "kind": BENCHMARK, "reason": None,
                     "pass": campaign_wall_s < CAMPAIGN_BUDGET_S})
    return rows


def failed_quality_targets(rows: list[dict]) -> list[dict]:
    """The rows that fail the campaign (quality targets with pass False)."""
    return [r for r in rows if r["kind"] == QUALITY and r["pass"] is False]


def summary_markdown(metrics: list[dict], targets: list[dict], wall_s: float | None, jobs: int) -> str:
    head = ("| scenario | first contact (s) | touchdown bounces / out (s) / longest (s) | losses (flickers) "
            "| mean f_n / expected (N) | settled f_n / expected (N) | force RMSE (N) | f ss err (N) "
            "| overshoot settled / incl. touchdown (N) | impact peak (N) | slide final err (m) | att max (deg) "
            "| solver failures | excess before guard: thrust (N) / rate (N/s) | guard steps | solve median / p99 (ms) "
            "| RTF |")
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
        lines.append(_summary_row(m))
    lines += ["", "f_n = -f_c,y (N, ground truth).  Touchdown: first touch to established contact (the first contact "
              "spell of >= 0.2 s); losses: spells >= 10 ms out of contact after it (shorter ones: flickers).  Expected "
              "f_n: the force reference (hybrid) or the desired compliance with the tip held at the wall face "
              "(cascaded, impedance).  Excess before the guard: the solver's u_0 against the bounds before the output "
              "guard clamps it.  Solve times and real-time factors depend on the machine's load.  Definitions: "
              "aphi/experiments/metrics.py, docs/METRICS.md.",
              "", "## Targets (issues 5 and 11)", "",
              "Quality targets set the exit code; benchmark targets (machine-bound) are reported only.", "",
              "| target | scenario | kind | value | limit | result |", "|---|---|---|---|---|---|"]
    for r in targets:
        lines.append(_target_row(r))
    return "\n".join(lines) + "\n"


def _summary_row(m: dict) -> str:
    c, tr, st, cons = m["contact"], m["tracking"], m["solve_time_ms"], m["constraints"]
    g = lambda k, spec="{:.2f}": _fmt(c.get(k), spec)  # noqa: E731
    flick = "-" if c.get("losses") is None else f"{c['losses']} ({c.get('contact_flickers')})"
    bounces = "-" if c.get("touchdown_bounces") is None else str(c["touchdown_bounces"])
    return (f"| {m['scenario']} | {g('first_contact_s', '{:.3f}')} "
            f"| {bounces} / {g('touchdown_out_of_contact_s', '{:.3f}')} / {g('touchdown_longest_spell_s', '{:.3f}')} "
            f"| {flick} | {g('mean_normal_force_N')} / {g('expected_normal_force_N')} "
            f"| {g('normal_force_ss_N')} / {g('expected_normal_force_ss_N')} | {g('force_rmse_N', '{:.3f}')} "
            f"| {g('force_ss_error_N', '{:.3f}')} | {g('force_overshoot_N')} / {g('force_overshoot_incl_touchdown_N')} "
            f"| {g('impact_peak_N', '{:.1f}')} | {_fmt(tr['slide_final_error_m'], '{:.3f}')} "
            f"| {_fmt(tr['attitude_max_deg'])} | {m['solver_failures']} "
            f"| {_fmt(cons.get('thrust_excess_before_guard_max_N'), '{:.2g}')} / "
            f"{_fmt(cons.get('thrust_rate_excess_before_guard_max_Nps'), '{:.2g}')} "
            f"| {_fmt(cons.get('guard_steps'), '{}')} | {_fmt(st['median'])} / {_fmt(st['p99'])} "
            f"| {_fmt(m['realtime_factor'], '{:.1f}')} |")


def _target_row(r: dict) -> str:
    v = r["value"]
    vs = ("[" + ", ".join(_fmt(x, "{:.3g}") for x in v) + "]") if isinstance(v, list) else (
        _fmt(v, "{:.3g}") if isinstance(v, float) else ("-" if v is None else str(v)))
    if r["pass"] is None:
        res = "reported"
    elif r["pass"]:
        res = "pass"
    else:
        res = "**FAIL**" if r["kind"] == QUALITY else "fail (benchmark)"
    if r.get("reason"):
        res += f": {r['reason']}"
    return (f"| {r['target']} | {r['scenario']} | {r['kind']} | {vs} | {'-' if r['limit'] is None else r['limit']} "
            f"| {res} |")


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
    p.add_argument("--out", default=None, help="output folder (default out/campaign; out/robustness for that suite)")
    p.add_argument("--suite", default="thesis", choices=SUITES,
                   help="thesis (config/scenarios/*.yaml, default) or robustness (config/scenarios/robustness/: "
                        "surfaces, plant, gusts; writes robustness.md, the pass/fail table)")
    p.add_argument("--seed", type=int, help="noise seed for every run (default: each scenario's)")
    p.add_argument("--truth", action="store_true", help="ground-truth feedback instead of pom's estimate")
    p.add_argument("--scenarios", help="comma-separated subset (default: all)")
    p.add_argument("--reuse", action="store_true",
                   help="keep runs whose runs/<name>/metrics.json exists (re-summarise without re-running them); "
                        f"refused unless every such file has metrics_version {METRICS_VERSION}")
    p.add_argument("--no-fail", action="store_true",
                   help="exit 0 even when a quality target fails (a failed run still exits 1)")
    overrides.add_argument(p)
    return p.parse_args(argv)


def load_reusable(out: Path, names: list[str]) -> tuple[dict, list[str]]:
    """({name: metrics} of the stored runs/<name>/metrics.json, [problems]): a file whose
    ``metrics_version`` is missing or not :data:`METRICS_VERSION` is a problem (stale)."""
    results, problems = {}, []
    for n in names:
        path = out / "runs" / n / "metrics.json"
        if not path.is_file():
            continue
        try:
            m = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            problems.append(f"{path}: unreadable ({exc})")
            continue
        version = m.get("metrics_version") if isinstance(m, dict) else None
        if version != METRICS_VERSION:
            problems.append(f"{path}: metrics_version {version if version is not None else 'missing'} "
                            f"(current {METRICS_VERSION})")
            continue
        results[n] = m
    return results, problems


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    valid = list_scenarios(args.suite)
    names = valid if not args.scenarios else [n.strip() for n in args.scenarios.split(",") if n.strip()]
    unknown = [n for n in names if n not in valid]
    if unknown:
        print(f"aphi campaign: unknown scenario(s) {unknown}; valid: {valid}", file=sys.stderr)
        return 2
    try:
        flat = overrides.from_args(args.param, names)
    except ConfigError as exc:
        print(f"aphi campaign: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or ("out/campaign" if args.suite == "thesis" else f"out/{args.suite}"))
    (out / "runs").mkdir(parents=True, exist_ok=True)
    if args.suite == "robustness":  # every case with the disturbance observer off and on
        from aphi.experiments.robustness import run_labels

        names = run_labels(names)
    results, errors = {}, {}
    if args.reuse:
        results, problems = load_reusable(out, names)
        if problems:
            print("aphi campaign: --reuse refused, stale metrics (computed with other definitions):\n  "
                  + "\n  ".join(problems) + "\nre-run those scenarios without --reuse (or delete the files)",
                  file=sys.stderr)
            return 2
    todo = [n for n in names if n not in results]
    jobs = [(n, str(out), args.seed, args.truth, flat) for n in sorted(todo, key=_cost, reverse=True)]
    n_jobs = max(1, min(args.jobs, len(jobs))) if jobs else 0
    t0 = time.perf_counter()
    _run_jobs(jobs, n_jobs, results, errors)
    wall = time.perf_counter() - t0
    sys.stderr.write("\n")
    if args.suite != "thesis":
        return _robustness_summaries(out, results, errors, wall, n_jobs, len(jobs))
    timed = set(names) == set(valid) and args.jobs == 2 and not args.reuse
    targets, figs = _write_summaries(out, results, errors, names, wall if timed else None,
                                     wall if not args.reuse else None, n_jobs)
    print(f"campaign: {len(results)} of {len(jobs)} runs in {wall:.0f} s (--jobs {n_jobs})")
    print(f"wrote {out / 'summary.json'}, {out / 'summary.md'}, {out / 'targets.json'}")
    for p in figs:
        print(f"wrote {p}")
    failed = failed_quality_targets(targets)
    _print_verdicts(targets, failed, errors)
    if errors:
        return 1
    return 1 if failed and not args.no_fail else 0


def _robustness_summaries(out: Path, results: dict, errors: dict, wall: float, n_jobs: int, n_run: int) -> int:
    """summary.json, summary.md, targets.json (the suite's rows) and robustness.md; 1 if a run failed."""
    from aphi.experiments import robustness

    ordered = [results[n] for n in sorted(results)]
    write_json(ordered, out / "summary.json")
    rows = robustness.write(out, results, errors)
    write_json(rows, out / "targets.json")
    md = summary_markdown(ordered, [], wall, n_jobs) + "\n" + robustness.markdown(rows)
    if errors:
        md += "\n## Failed runs\n\n" + "".join(f"- {n}: {e}\n" for n, e in errors.items())
    (out / "summary.md").write_text(md)
    print(f"campaign (robustness): {len(results)} of {n_run} runs in {wall:.0f} s (--jobs {n_jobs})")
    print(f"wrote {out / 'summary.json'}, {out / 'summary.md'}, {out / 'targets.json'}, {out / 'robustness.md'}")
    print(robustness.markdown(rows).splitlines()[-1])
    return 1 if errors else 0


def _run_jobs(jobs: list, n_jobs: int, results: dict, errors: dict) -> None:
    """Run ``jobs`` ((name, out, seed, truth, -p overrides), ...) on ``n_jobs`` spawned workers, with a progress
    bar on stderr (runs done, elapsed time, the last run); each run's metrics go into ``results``, a failed
    run's error text into ``errors``, by scenario name, in the order the runs end."""
    if not jobs:
        return
    from aphi.experiments.progress import CampaignProgress

    bar = CampaignProgress(len(jobs))
    ctx = mp.get_context("spawn")
    with ctx.Pool(n_jobs) as pool:
        it = pool.imap_unordered(_worker, jobs, chunksize=1)
        done = 0
        while done < len(jobs):
            try:
                name, m, err, _ = it.next(timeout=1.0)
            except mp.TimeoutError:
                bar.tick()  # keep the elapsed time ticking
                continue
            done += 1
            if err is None:
                results[name] = m
                bar.done(f"{name} {m['realtime_factor']:.1f}x")
            else:
                errors[name] = err
                bar.done(f"{name} FAILED")
    bar.close()


def _write_summaries(out: Path, results: dict, errors: dict, names: list[str], targets_wall_s: float | None,
                     summary_wall_s: float | None, n_jobs: int) -> tuple[list[dict], list[Path]]:
    """Judge the runs (the campaign wall time ``targets_wall_s`` only for a full, timed campaign)
    and write summary.json, targets.json, the campaign figures and summary.md (with
    ``summary_wall_s`` and the failed runs); returns (the targets, the figure paths)."""
    ordered = [results[n] for n in _order(list(results))]
    by_name = {m["scenario"]: m for m in ordered}
    targets = evaluate_targets(by_name, targets_wall_s, names=_order(names), errors=errors)
    write_json(ordered, out / "summary.json")
    write_json(targets, out / "targets.json")
    T_s_ms = ordered[0]["nmpc"]["T_s"] * 1e3 if ordered else 4.0
    figs = campaign_figures(out, list(results), T_s_ms)
    md = summary_markdown(ordered, targets, summary_wall_s, n_jobs)
    if errors:
        md += "\n## Failed runs\n\n" + "".join(f"- {n}: {e}\n" for n, e in errors.items())
    (out / "summary.md").write_text(md)
    return targets, figs


def _print_verdicts(targets: list[dict], failed: list[dict], errors: dict) -> None:
    """The target counts, each failed quality target on stdout, each failed run on stderr."""
    bench = [r for r in targets if r["kind"] == BENCHMARK and r["pass"] is False]
    print(f"targets: {sum(1 for r in targets if r['pass'])} pass, {len(failed)} quality targets fail, "
          f"{len(bench)} benchmark targets fail (machine-bound, not judged)")
    for r in failed:
        print(f"FAIL {r['scenario']}: {r['target']} (value {r['value']}, limit {r['limit']}"
              f"{'; ' + r['reason'] if r.get('reason') else ''})")
    for n, e in errors.items():
        print(f"run {n} failed: {e}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
