"""Run metrics (the ``metrics.json`` of issue 5), computed from ground truth.

Definitions (the issue's, made precise here):

- in contact: normal force f_n = -f_c,y (F_S; pushing gives f_c,y < 0) above 0.05 N;
- loss: a maximal spell out of contact lasting at least 10 ms inside the push or slide phase
  and from 1 s after the first contact on (spells cut by the window count by their part inside;
  the log is per control step, so a spell lasts n T_s);
- force window: the push and slide phases from 2 s after the first contact; force_rmse_N and
  mean_normal_force_N over it; force_ss_error_N = mean of f_c,y - f_r,y over the last 2 s of the
  push phase (> 0: pushing less than asked); force_overshoot_N = the largest |f_c,y| - |f_r,y|
  (>= 0) in the push phase once contact is established: from 50 ms into the first spell of
  continuous contact lasting at least 0.2 s.  That leaves out the collision impulse of the first
  touch and of the bounces (no force controller acts on them: at the 0.045 m/s approach the
  first touch is one 4 ms step of about 24 N, before any force feedback); they are reported
  beside as impact_peak_N (largest f_n in the first 0.5 s after the first contact), and the
  literal whole-phase value as force_overshoot_incl_impact_N.  Force errors are null for
  controllers without a force reference;
- position errors on the unconstrained axes against the desired trajectory: all three axes
  outside contact phases, x and z in the push and slide phases; position_rmse_m is the RMS
  of that error norm over the whole run; slide_final_error_m is the x/z error averaged over the
  last 0.1 s of the slide phase; attitude_max_deg is the largest |eta - eta_r| (wrapped) of any
  angle over the run;
- violations: the largest amount by which an applied command exceeded a bound: the thrust
  command gamma against [thrust_min, gamma_max] and u = gamma_dot against the exact rate bounds
  at the previous command (0 when none).

All functions take plain arrays (testable on synthetic signals); :func:`compute_metrics` maps a
:class:`~aphi.harness.ClosedLoopLog` onto them.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

CONTACT_THRESHOLD_N = 0.05
LOSS_MIN_DURATION_S = 0.010
LOSS_GRACE_S = 1.0
FORCE_WINDOW_DELAY_S = 2.0
SS_WINDOW_S = 2.0
SLIDE_FINAL_WINDOW_S = 0.1
IMPACT_WINDOW_S = 0.5
ESTABLISHED_SPELL_S = 0.2
ESTABLISHED_DELAY_S = 0.05
CONTACT_PHASES = ("push", "slide")


def _none_if_nan(x) -> float | None:
    if x is None:
        return None
    x = float(x)
    return None if not math.isfinite(x) else x


def phase_mask(phase: Sequence[str], names: Sequence[str]) -> np.ndarray:
    """Boolean mask of the samples whose phase label is in ``names``."""
    return np.array([p in names for p in phase], dtype=bool)


def in_contact(f_contact_y: np.ndarray, threshold: float = CONTACT_THRESHOLD_N) -> np.ndarray:
    """In contact: normal force -f_c,y above ``threshold`` (N)."""
    return -np.asarray(f_contact_y, dtype=float) > threshold


def first_contact_time(t: np.ndarray, contact: np.ndarray) -> float | None:
    """Time of the first sample in contact (None if never)."""
    idx = np.flatnonzero(contact)
    return float(t[idx[0]]) if idx.size else None


def spells(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True as (start, stop) index pairs, stop exclusive."""
    m = np.asarray(mask, dtype=np.int8)
    d = np.diff(np.r_[0, m, 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def count_losses(t: np.ndarray, contact: np.ndarray, window: np.ndarray, dt: float,
                 min_duration_s: float = LOSS_MIN_DURATION_S) -> int:
    """Spells out of contact inside ``window`` lasting at least ``min_duration_s`` (n samples = n dt)."""
    out = np.asarray(window, dtype=bool) & ~np.asarray(contact, dtype=bool)
    return sum(1 for a, b in spells(out) if (b - a) * dt >= min_duration_s - 1e-9)


def loss_window(t: np.ndarray, phase_contact: np.ndarray, t_first: float | None,
                grace_s: float = LOSS_GRACE_S) -> np.ndarray:
    """Push/slide samples from ``grace_s`` after the first contact (empty if no contact)."""
    if t_first is None:
        return np.zeros_like(phase_contact, dtype=bool)
    return phase_contact & (t >= t_first + grace_s - 1e-9)


def last_window(t: np.ndarray, mask: np.ndarray, length_s: float) -> np.ndarray:
    """The samples of ``mask`` within ``length_s`` of its last sample."""
    idx = np.flatnonzero(mask)
    if not idx.size:
        return np.zeros_like(mask, dtype=bool)
    t_end = t[idx[-1]]
    return mask & (t > t_end - length_s + 1e-9)


def established_contact_time(t: np.ndarray, contact: np.ndarray, dt: float,
                             spell_s: float = ESTABLISHED_SPELL_S, delay_s: float = ESTABLISHED_DELAY_S):
    """``delay_s`` after the start of the first continuous contact spell lasting ``spell_s`` (None if none)."""
    for a, b in spells(contact):
        if (b - a) * dt >= spell_s - 1e-9:
            return float(t[a]) + delay_s
    return None


def force_overshoot(f_y: np.ndarray, f_ref_y: np.ndarray, window: np.ndarray) -> float | None:
    """Largest |f_c,y| - |f_r,y| in ``window`` where the reference is non-zero (>= 0; None if empty)."""
    w = window & (np.abs(f_ref_y) > 0.0)
    if not w.any():
        return None
    return max(0.0, float(np.max(np.abs(f_y[w]) - np.abs(f_ref_y[w]))))


def rms(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def bound_violation(value: np.ndarray, lo, hi) -> float:
    """Largest amount by which ``value`` leaves [lo, hi] (0 when inside; NaN samples ignored)."""
    v = np.asarray(value, dtype=float)
    excess = np.maximum(np.asarray(lo) - v, v - np.asarray(hi))
    excess = excess[np.isfinite(excess)]
    return max(0.0, float(np.max(excess))) if excess.size else 0.0


def wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


def contact_metrics(t, f_contact, f_ref, phase, *, dt: float, has_force_reference: bool) -> dict:
    """The ``contact`` block (plus extra keys) from F_S contact forces and references."""
    t = np.asarray(t, dtype=float)
    f_y = np.asarray(f_contact, dtype=float)[:, 1]
    fr_y = np.asarray(f_ref, dtype=float)[:, 1]
    contact = in_contact(f_y)
    t_first = first_contact_time(t, contact)
    in_cp = phase_mask(phase, CONTACT_PHASES)
    push = phase_mask(phase, ("push",))
    slide = phase_mask(phase, ("slide",))
    lw = loss_window(t, in_cp, t_first)
    losses = count_losses(t, contact, lw, dt)
    loss_spells = [(a, b) for a, b in spells(lw & ~contact) if (b - a) * dt >= LOSS_MIN_DURATION_S - 1e-9]
    out = {"first_contact_s": t_first, "losses": int(losses), "mean_normal_force_N": None, "force_rmse_N": None,
           "force_ss_error_N": None, "force_overshoot_N": None}
    if t_first is None:
        out.update(time_out_of_contact_s=None, longest_loss_s=0.0)
        return out
    fw = in_cp & (t >= t_first + FORCE_WINDOW_DELAY_S - 1e-9)
    if fw.any():
        out["mean_normal_force_N"] = float(np.mean(-f_y[fw]))
    out["time_out_of_contact_s"] = float(np.sum(lw & ~contact) * dt)
    out["longest_loss_s"] = float(max(((b - a) * dt for a, b in loss_spells), default=0.0))
    out["max_normal_force_N"] = float(np.max(-f_y[in_cp])) if in_cp.any() else None
    imp = (t >= t_first) & (t < t_first + IMPACT_WINDOW_S)
    out["impact_peak_N"] = float(np.max(-f_y[imp]))
    if has_force_reference:
        err = f_y - fr_y
        out["force_rmse_N"] = rms(err[fw]) if fw.any() else None
        ss = last_window(t, push & (t >= t_first), SS_WINDOW_S)
        out["force_ss_error_N"] = float(np.mean(err[ss])) if ss.any() else None
        t_est = established_contact_time(t, contact, dt)
        out["contact_established_s"] = t_est
        if t_est is not None:
            out["force_overshoot_N"] = force_overshoot(f_y, fr_y, push & (t >= t_est - 1e-9))
        out["force_overshoot_incl_impact_N"] = force_overshoot(f_y, fr_y, push & (t >= t_first))
        # force shortfall: how much less than asked was pushed (N, > 0 = short), per phase
        for name, m in (("push", push & fw), ("slide", slide & fw)):
            out[f"force_shortfall_{name}_N"] = (float(np.mean(np.abs(fr_y[m]) - (-f_y[m]))) if m.any() else None)
        out["force_reference_N"] = float(fr_y[fw][0]) if fw.any() else None
    return out


def tracking_metrics(t, p, p_des, eta, eta_ref, phase) -> dict:
    """The ``tracking`` block: unconstrained-axis position errors and the attitude error."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(p, dtype=float) - np.asarray(p_des, dtype=float)
    in_cp = phase_mask(phase, CONTACT_PHASES)
    e_free = e.copy()
    e_free[in_cp, 1] = 0.0                         # y is the motion-constrained axis in contact
    norm = np.linalg.norm(e_free, axis=1)
    slide = phase_mask(phase, ("slide",))
    final = None
    x_final = None
    if slide.any():
        w = last_window(t, slide, SLIDE_FINAL_WINDOW_S)
        final = float(np.mean(np.linalg.norm(e[w][:, [0, 2]], axis=1)))
        x_final = float(np.mean(np.asarray(p)[w, 0]))
    att = np.degrees(np.abs(wrap(np.asarray(eta, dtype=float) - np.asarray(eta_ref, dtype=float))))
    cp_att = att[in_cp]
    return {"position_rmse_m": rms(norm), "slide_final_error_m": final, "attitude_max_deg": float(np.max(att)),
            "position_max_error_m": float(np.max(norm)), "slide_final_x_m": x_final,
            "attitude_max_contact_deg": float(np.max(cp_att)) if cp_att.size else None,
            "roll_pitch_max_deg": float(np.max(np.degrees(np.abs(np.asarray(eta)[:, :2]))))}


def constraint_metrics(gamma_cmd, u, u_lo, u_hi, thrust_min_n: float, thrust_max_n: float,
                       thrust_applied=None) -> dict:
    """The ``constraints`` block: largest bound excesses of the applied commands (0 when none)."""
    g = np.asarray(gamma_cmd, dtype=float)
    out = {"thrust_violation_max_N": bound_violation(g, thrust_min_n, thrust_max_n),
           "thrust_rate_violation_max_Nps": bound_violation(u, u_lo, u_hi),
           "thrust_max_bound_N": float(thrust_max_n),
           "thrust_cmd_max_N": float(np.nanmax(g)), "thrust_cmd_min_N": float(np.nanmin(g)),
           "steps_at_thrust_max": int(np.sum(np.any(g >= thrust_max_n - 1e-6, axis=1)))}
    if thrust_applied is not None:
        out["thrust_applied_max_N"] = float(np.nanmax(thrust_applied))
    return out


def solve_time_metrics(t_solve_ms: np.ndarray, T_s: float) -> tuple[dict, int]:
    """({mean, median, p99, max} in ms, deadline misses = steps over T_s)."""
    x = np.asarray(t_solve_ms, dtype=float)
    x = x[np.isfinite(x)]
    if not x.size:
        return {"mean": None, "median": None, "p99": None, "max": None}, 0
    stats = {"mean": float(np.mean(x)), "median": float(np.median(x)), "p99": float(np.percentile(x, 99)),
             "max": float(np.max(x))}
    return stats, int(np.sum(x > T_s * 1e3))


def compute_metrics(log, scenario, *, nmpc, robot, mode: str, feedback: str, seed: int) -> dict:
    """The metrics.json object of one run (issue 5 keys first, extras beside them)."""
    dt = nmpc.T_s
    sim_time = float(len(log.t) * dt)
    solve, misses = solve_time_metrics(log.t_solve_ms, dt)
    failures = int(sum(1 for s in log.status if s != "ok"))
    contact = contact_metrics(log.t, log.f_contact_truth, log.f_ref, log.phase, dt=dt,
                              has_force_reference=scenario.has_force_reference)
    tracking = tracking_metrics(log.t, log.p_world_ee, log.p_des, log.eta, log.eta_ref, log.phase)
    if scenario.task != "slide":
        tracking["slide_final_error_m"] = None
    cons = constraint_metrics(log.gamma_cmd, log.u, log.u_lo, log.u_hi, robot.rotors.thrust_min_n,
                              nmpc.thrust_max_n, log.thrust_applied)
    wall = float(log.wall_time_s)
    collision = np.asarray(log.body_collision, dtype=bool) if log.body_collision is not None else np.zeros(0, bool)
    return {
        "scenario": scenario.name,
        "controller": scenario.controller,
        "task": scenario.task,
        "wall": scenario.wall,
        "mode": mode,
        "seed": int(seed),
        "sim_time_s": sim_time,
        "wall_time_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else None,
        "solve_time_ms": solve,
        "deadline_misses": misses,
        "solver_failures": failures,
        "contact": contact,
        "tracking": tracking,
        "constraints": cons,
        # extras
        "feedback": feedback,
        "nmpc": {"N": nmpc.N, "T_st": nmpc.T_st, "T_s": nmpc.T_s, "thrust_max_N": nmpc.thrust_max_n},
        "body_collision": bool(collision.any()),
        "body_collision_steps": int(collision.sum()),
        "estimate_invalid_steps": int(np.sum(~np.asarray(log.estimate_valid, dtype=bool)))
        if log.estimate_valid is not None else 0,
        "counters": {k: int(v) for k, v in dict(log.counters).items()},
    }
