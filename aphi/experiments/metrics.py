"""Run metrics (the ``metrics.json`` of issues 5 and 11), computed from ground truth.

Definitions (reasoning and measurements: docs/METRICS.md).  Every array is per control step
(T_s = 4 ms); a spell of n samples lasts n T_s; f_n = -f_c,y (F_S; pushing gives f_c,y < 0).

- in contact: f_n > 0.05 N.  first_contact_s: the first sample in contact (null: never).
- established: contact_established_s = the start of the first continuous contact spell lasting
  >= 0.2 s (null: never).  A task has a contact phase (push, slide); when it never touches or
  never establishes contact, every contact value below is null and every contact target fails.
- touchdown, from first contact to established (to the end of the contact phases if never
  established): touchdown_bounces = the out-of-contact spells in it (any length),
  touchdown_out_of_contact_s = their total time, touchdown_longest_spell_s = the longest,
  touchdown_duration_s = contact_established_s - first_contact_s.
- loss: an out-of-contact spell inside the contact phases after establishment lasting >= 10 ms
  (3 control steps; a spell cut by a phase boundary counts its part inside).  losses, longest_loss_s;
  the shorter spells (1-2 steps) are contact_flickers; time_out_of_contact_s = all time out of
  contact in that window, flickers included.
- expected normal force: hybrid: -f_r,y; cascaded and impedance: the desired compliance (admittance
  or impedance M, D, K on the wall normal) with the tip held at the wall face y_W:
  f_exp = max(0, K d + D d' + M d''), d = p_d,y - y_W the commanded depth of the desired
  trajectory (d', d'' by finite differences of p_d,y); at a hold it is the static K d.
- force window: the contact phases from 2 s after first contact.  mean_normal_force_N and
  expected_normal_force_N are means over it, normal_force_error_N their difference,
  normal_force_rmse_N the RMS of f_n - f_exp over it; normal_force_rmse_settling_N the same from
  establishment to the force window (how the force settles after the touchdown).  Steady
  window: the last 2 s of the push phase; normal_force_ss_N and expected_normal_force_ss_N are
  means over it.
- hybrid only (a force reference): force_rmse_N (f_c,y - f_r,y over the force window),
  force_ss_error_N (its mean over the steady window; > 0: pushing less than asked),
  force_overshoot_N = the largest |f_c,y| - |f_r,y| (>= 0) in the push phase from establishment,
  force_overshoot_incl_touchdown_N the same from first contact; impact_peak_N (every controller)
  = the largest f_n in the first 0.5 s after first contact.
- tangential (F_S: f_t = (f_c,x, f_c,z), every controller): mean_tangential_force_N = the mean of
  |f_t| over the force window, mean_tangential_force_slide_N over its slide part,
  tangential_normal_ratio_slide = the mean of |f_t| / f_n over its samples in contact (the friction met).
- tracking: position errors on the unconstrained axes against the desired trajectory (all three
  outside the contact phases, x and z in them): position_rmse_m over the run, slide_final_error_m
  (x/z over the last 0.1 s of the slide phase); attitude_max_deg = the largest wrapped |eta - eta_r|.
- bounds before the guard (``u_solver``, the controller's u_0 before its output guard):
  thrust_excess_before_guard_max_N = the largest excess of gamma_prev + T_s u_solver over
  [thrust_min, gamma_max], thrust_rate_excess_before_guard_max_Nps = the largest excess of
  u_solver over the exact rate bounds at gamma_prev (null if not recorded), guard_steps = the
  controller's ``bound_guard`` count; thrust_applied_excess_N = the largest excess of the
  thrust the rotors produced over [thrust_min, gamma_max].  After the guard (applied commands,
  0 by construction in-process): thrust_violation_max_N, thrust_rate_violation_max_Nps.

- options (issue 13): which of the interaction options the run's NMPC had on
  (``contact_prediction``, ``impact_model``, ``friction_prediction``, ``friction_estimation``,
  ``interaction_constraints``; config/controllers.yaml ``nmpc``), and with any on ``predictive``.

All functions take plain arrays (testable on synthetic signals); :func:`compute_metrics` maps a
:class:`~aphi.harness.ClosedLoopLog` onto them.  ``METRICS_VERSION`` is stamped into every
metrics.json and bumped whenever a definition changes.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

METRICS_VERSION = 2
"""1 (unstamped): the issue-5 definitions (losses from 1 s after first contact, overshoot from
50 ms into the established spell, bounds on the applied commands); 2: these."""
CONTACT_THRESHOLD_N = 0.05
LOSS_MIN_DURATION_S = 0.010
FORCE_WINDOW_DELAY_S = 2.0
SS_WINDOW_S = 2.0
SLIDE_FINAL_WINDOW_S = 0.1
IMPACT_WINDOW_S = 0.5
ESTABLISHED_SPELL_S = 0.2
CONTACT_PHASES = ("push", "slide")
NORMAL_AXIS = 1
"""y_S: the surface normal (F_S axis; F_W positions are rotated into F_S first unless R_S = I)."""

#: Keys of the contact block that are null when contact is never established.
CONTACT_KEYS = ("losses", "longest_loss_s", "contact_flickers", "time_out_of_contact_s", "mean_normal_force_N",
                "expected_normal_force_N", "normal_force_error_N", "normal_force_rmse_N",
                "normal_force_rmse_settling_N", "normal_force_ss_N",
                "expected_normal_force_ss_N", "force_rmse_N", "force_ss_error_N", "force_overshoot_N",
                "force_overshoot_incl_touchdown_N", "max_normal_force_N", "force_reference_N",
                "force_shortfall_push_N", "force_shortfall_slide_N", "mean_tangential_force_N",
                "mean_tangential_force_slide_N", "tangential_normal_ratio_slide")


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


def last_window(t: np.ndarray, mask: np.ndarray, length_s: float) -> np.ndarray:
    """The samples of ``mask`` within ``length_s`` of its last sample."""
    idx = np.flatnonzero(mask)
    if not idx.size:
        return np.zeros_like(mask, dtype=bool)
    t_end = t[idx[-1]]
    return mask & (t > t_end - length_s + 1e-9)


def established_contact_time(t: np.ndarray, contact: np.ndarray, dt: float,
                             spell_s: float = ESTABLISHED_SPELL_S) -> float | None:
    """Start of the first continuous contact spell lasting ``spell_s`` (None if none)."""
    for a, b in spells(contact):
        if (b - a) * dt >= spell_s - 1e-9:
            return float(t[a])
    return None


def touchdown(t: np.ndarray, contact: np.ndarray, t_first: float, t_est: float | None, in_cp: np.ndarray,
              dt: float) -> dict:
    """The out-of-contact spells from ``t_first`` to ``t_est`` (to the last contact-phase sample
    if None): {touchdown_bounces, touchdown_out_of_contact_s, touchdown_longest_spell_s,
    touchdown_duration_s (None if never established)}."""
    if t_est is not None:
        window = (t >= t_first - 1e-9) & (t < t_est - 1e-9)
    else:
        idx = np.flatnonzero(in_cp)
        t_end = float(t[idx[-1]]) if idx.size else float(t[-1])
        window = (t >= t_first - 1e-9) & (t <= t_end + 1e-9)
    lengths = [(b - a) * dt for a, b in spells(window & ~contact)]
    return {"touchdown_bounces": len(lengths), "touchdown_out_of_contact_s": float(sum(lengths)),
            "touchdown_longest_spell_s": float(max(lengths, default=0.0)),
            "touchdown_duration_s": None if t_est is None else t_est - t_first}


def losses_after(contact: np.ndarray, window: np.ndarray, dt: float,
                 min_duration_s: float = LOSS_MIN_DURATION_S) -> dict:
    """{losses, longest_loss_s, contact_flickers, time_out_of_contact_s} of the out-of-contact
    spells inside ``window`` (a loss lasts at least ``min_duration_s``, a flicker less)."""
    lengths = [(b - a) * dt for a, b in spells(np.asarray(window, bool) & ~np.asarray(contact, bool))]
    lost = [x for x in lengths if x >= min_duration_s - 1e-9]
    return {"losses": len(lost), "longest_loss_s": float(max(lost, default=0.0)),
            "contact_flickers": len(lengths) - len(lost), "time_out_of_contact_s": float(sum(lengths))}


def expected_normal_force(t: np.ndarray, p_des_normal_m: np.ndarray, wall_normal_m: float,
                          compliance: tuple[float, float, float]) -> np.ndarray:
    """f_exp = max(0, K d + D d' + M d'') (N), d = p_d,n - wall (m), (K,) arrays; ``compliance`` = (M, D, K)
    on the wall normal.  The force the desired compliance gives with the tip held at the wall face."""
    M, D, K = compliance
    d = np.asarray(p_des_normal_m, dtype=float) - wall_normal_m
    t = np.asarray(t, dtype=float)
    if t.size < 3:
        return np.maximum(0.0, K * d)
    v = np.gradient(d, t)
    a = np.gradient(v, t)
    return np.maximum(0.0, K * d + D * v + M * a)


def force_overshoot(f_y: np.ndarray, f_ref_y: np.ndarray, window: np.ndarray) -> float | None:
    """Largest |f_c,y| - |f_r,y| in ``window`` where the reference is non-zero (>= 0; None if empty)."""
    w = window & (np.abs(f_ref_y) > 0.0)
    if not w.any():
        return None
    return max(0.0, float(np.max(np.abs(f_y[w]) - np.abs(f_ref_y[w]))))


def rms(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _mean(x: np.ndarray, mask: np.ndarray) -> float | None:
    return float(np.mean(x[mask])) if mask.any() else None


def bound_violation(value: np.ndarray, lo, hi) -> float:
    """Largest amount by which ``value`` leaves [lo, hi] (0 when inside; NaN samples ignored)."""
    v = np.asarray(value, dtype=float)
    excess = np.maximum(np.asarray(lo) - v, v - np.asarray(hi))
    excess = excess[np.isfinite(excess)]
    return max(0.0, float(np.max(excess))) if excess.size else 0.0


def bound_excess(value: np.ndarray, lo, hi) -> float | None:
    """:func:`bound_violation`, but None when ``value`` has no finite sample (not recorded)."""
    v = np.asarray(value, dtype=float)
    return bound_violation(v, lo, hi) if np.isfinite(v).any() else None


def wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


def _force_block(t, f_y, fr_y, f_exp, fw, ss, settling, push, slide, t_first, t_est,
                 has_force_reference) -> dict:
    """The force values of an established contact (see the module doc)."""
    f_n = -f_y
    out = {"mean_normal_force_N": _mean(f_n, fw), "expected_normal_force_N": _mean(f_exp, fw),
           "normal_force_rmse_N": rms((f_n - f_exp)[fw]) if fw.any() else None,
           "normal_force_rmse_settling_N": rms((f_n - f_exp)[settling]) if settling.any() else None,
           "normal_force_ss_N": _mean(f_n, ss), "expected_normal_force_ss_N": _mean(f_exp, ss)}
    m, e = out["mean_normal_force_N"], out["expected_normal_force_N"]
    out["normal_force_error_N"] = None if m is None or e is None else m - e
    if has_force_reference:
        err = f_y - fr_y
        out["force_rmse_N"] = rms(err[fw]) if fw.any() else None
        out["force_ss_error_N"] = _mean(err, ss)
        out["force_overshoot_N"] = force_overshoot(f_y, fr_y, push & (t >= t_est - 1e-9))
        out["force_overshoot_incl_touchdown_N"] = force_overshoot(f_y, fr_y, push & (t >= t_first - 1e-9))
        # force shortfall: how much less than asked was pushed (N, > 0 = short), per phase
        for name, mk in (("push", push & fw), ("slide", slide & fw)):
            out[f"force_shortfall_{name}_N"] = _mean(np.abs(fr_y) - f_n, mk)
        out["force_reference_N"] = float(fr_y[fw][0]) if fw.any() else None
    return out


def contact_metrics(t, f_contact, f_ref, phase, *, dt: float, has_force_reference: bool, p_des=None,
                    wall_normal_m: float | None = None, compliance: tuple[float, float, float] | None = None) -> dict:
    """The ``contact`` block from F_S contact forces (K, 3), references (K, 3) and phase labels (K,).

    ``p_des`` (K, 3) F_W, ``wall_normal_m`` and ``compliance`` (M, D, K on the normal) give the
    expected force of cascaded / impedance runs (without them: the force reference)."""
    t = np.asarray(t, dtype=float)
    f_y = np.asarray(f_contact, dtype=float)[:, NORMAL_AXIS]
    fr_y = np.asarray(f_ref, dtype=float)[:, NORMAL_AXIS]
    contact = in_contact(f_y)
    t_first = first_contact_time(t, contact)
    in_cp = phase_mask(phase, CONTACT_PHASES)
    push = phase_mask(phase, ("push",))
    slide = phase_mask(phase, ("slide",))
    t_est = established_contact_time(t, contact, dt) if t_first is not None else None
    out = {"first_contact_s": t_first, "contact_established_s": t_est, "contact_established": t_est is not None,
           **{k: None for k in CONTACT_KEYS}, "impact_peak_N": None}
    if t_first is None:
        out.update(touchdown_bounces=None, touchdown_out_of_contact_s=None, touchdown_longest_spell_s=None,
                   touchdown_duration_s=None)
        return out
    out.update(touchdown(t, contact, t_first, t_est, in_cp, dt))
    imp = (t >= t_first - 1e-9) & (t < t_first + IMPACT_WINDOW_S - 1e-9)
    out["impact_peak_N"] = float(np.max(-f_y[imp]))
    if t_est is None:
        return out
    out.update(losses_after(contact, in_cp & (t >= t_est - 1e-9), dt))
    out["max_normal_force_N"] = float(np.max(-f_y[in_cp])) if in_cp.any() else None
    if compliance is not None and p_des is not None and wall_normal_m is not None:
        f_exp = expected_normal_force(t, np.asarray(p_des, dtype=float)[:, NORMAL_AXIS], wall_normal_m, compliance)
    else:
        f_exp = np.abs(fr_y)
    fw = in_cp & (t >= t_first + FORCE_WINDOW_DELAY_S - 1e-9)
    ss = last_window(t, push & (t >= t_first - 1e-9), SS_WINDOW_S)
    settling = in_cp & (t >= t_est - 1e-9) & ~fw & (t >= t_first)
    out.update(_force_block(t, f_y, fr_y, f_exp, fw, ss, settling, push, slide, t_first, t_est,
                            has_force_reference))
    out.update(tangential_block(f_contact, fw, slide))
    return out


def tangential_block(f_contact, fw: np.ndarray, slide: np.ndarray) -> dict:
    """The tangential components of the contact force in F_S (x_S, z_S: the friction and any
    sideways push): mean_tangential_force_N = the mean of |f_t| = sqrt(f_x^2 + f_z^2) over the force
    window, mean_tangential_force_slide_N over its slide part, tangential_normal_ratio_slide =
    the mean of |f_t| / f_n over its samples in contact (the friction coefficient the slide met;
    null without a slide)."""
    f = np.asarray(f_contact, dtype=float)
    f_t = np.hypot(f[:, 0], f[:, 2])
    f_n = -f[:, NORMAL_AXIS]
    sl = slide & fw
    touching = sl & in_contact(f[:, NORMAL_AXIS])
    return {"mean_tangential_force_N": _mean(f_t, fw), "mean_tangential_force_slide_N": _mean(f_t, sl),
            "tangential_normal_ratio_slide": _mean(f_t / np.where(touching, f_n, 1.0), touching)}


def tracking_metrics(t, p, p_des, eta, eta_ref, phase, surface=None) -> dict:
    """The ``tracking`` block: unconstrained-axis position errors (in F_S: the normal y_S is the
    constrained axis in contact) and the attitude error.  ``p``, ``p_des`` (K, 3) in F_W; ``surface``
    (SurfaceParams, None: R_S = I) rotates the errors into F_S and gives x_S of ``slide_final_x_m``."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(p, dtype=float) - np.asarray(p_des, dtype=float)
    p_x = np.asarray(p, dtype=float)[:, 0]
    if surface is not None and not surface.is_identity:
        e = surface.vector_to_surface(e)
        p_x = (np.asarray(p, dtype=float) - np.asarray(surface.point_m)) @ surface.R_world_surface[:, 0]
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
        x_final = float(np.mean(p_x[w]))
    att = np.degrees(np.abs(wrap(np.asarray(eta, dtype=float) - np.asarray(eta_ref, dtype=float))))
    cp_att = att[in_cp]
    return {"position_rmse_m": rms(norm), "slide_final_error_m": final, "attitude_max_deg": float(np.max(att)),
            "position_max_error_m": float(np.max(norm)), "slide_final_x_m": x_final,
            "attitude_max_contact_deg": float(np.max(cp_att)) if cp_att.size else None,
            "roll_pitch_max_deg": float(np.max(np.degrees(np.abs(np.asarray(eta)[:, :2]))))}


def constraint_metrics(gamma_cmd, u, u_lo, u_hi, thrust_min_n: float, thrust_max_n: float,
                       thrust_applied=None, *, u_solver=None, gamma_prev=None, T_s: float | None = None,
                       guard_steps: int | None = None) -> dict:
    """The ``constraints`` block, arrays (K, 6): N for gamma, N/s for u and its bounds.

    Before the guard (``u_solver``, with ``gamma_prev`` and ``T_s``): the excess of the solver's
    u_0 over the rate bounds [u_lo, u_hi] and of the thrust it gives over [thrust_min_n,
    thrust_max_n]; after it: the applied commands ``gamma_cmd`` and ``u``; ``thrust_applied``
    against the same thrust bounds.  Excesses are >= 0, None when the input was not recorded."""
    g = np.asarray(gamma_cmd, dtype=float)
    out = {"thrust_violation_max_N": bound_violation(g, thrust_min_n, thrust_max_n),
           "thrust_rate_violation_max_Nps": bound_violation(u, u_lo, u_hi),
           "thrust_excess_before_guard_max_N": None, "thrust_rate_excess_before_guard_max_Nps": None,
           "guard_steps": None if guard_steps is None else int(guard_steps),
           "thrust_min_bound_N": float(thrust_min_n), "thrust_max_bound_N": float(thrust_max_n),
           "thrust_cmd_max_N": float(np.nanmax(g)), "thrust_cmd_min_N": float(np.nanmin(g)),
           "steps_at_thrust_max": int(np.sum(np.any(g >= thrust_max_n - 1e-6, axis=1))),
           "thrust_applied_max_N": None, "thrust_applied_min_N": None, "thrust_applied_excess_N": None}
    if u_solver is not None:
        us = np.asarray(u_solver, dtype=float)
        out["thrust_rate_excess_before_guard_max_Nps"] = bound_excess(us, u_lo, u_hi)
        if gamma_prev is None or T_s is None:
            raise ValueError("constraint_metrics: u_solver needs gamma_prev and T_s for the thrust excess")
        out["thrust_excess_before_guard_max_N"] = bound_excess(np.asarray(gamma_prev, dtype=float) + T_s * us,
                                                               thrust_min_n, thrust_max_n)
    if thrust_applied is not None and np.isfinite(np.asarray(thrust_applied, dtype=float)).any():
        ta = np.asarray(thrust_applied, dtype=float)
        out["thrust_applied_max_N"] = float(np.nanmax(ta))
        out["thrust_applied_min_N"] = float(np.nanmin(ta))
        out["thrust_applied_excess_N"] = bound_excess(ta, thrust_min_n, thrust_max_n)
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


def scenario_compliance(scenario, nmpc, admittance=None) -> tuple[float, float, float] | None:
    """(M, D, K) on the wall normal of the compliance that sets a cascaded or predictive-admittance
    (``admittance``, default config/controllers.yaml) or impedance (``nmpc.impedance``) run's force; None for hybrid."""
    if scenario.controller in ("cascaded", "admittance"):
        if admittance is None:
            from aphi_control.core.nmpc_config import load_admittance

            admittance = load_admittance()
        p = admittance
    elif scenario.controller == "impedance":
        p = nmpc.impedance
    else:
        return None
    return float(p.mass[NORMAL_AXIS]), float(p.damping[NORMAL_AXIS]), float(p.stiffness[NORMAL_AXIS])


def surface_normal_offset(surface, p_world) -> tuple[float, np.ndarray]:
    """(y_S . point (m), ``p_world`` (K, 3) in F_S axes): the face is y_S . p = the offset.  With
    R_S = I: (point_y, p_world unchanged), exactly the thesis arithmetic."""
    if surface.is_identity:
        return float(surface.point_m[1]), p_world
    n = surface.normal_world
    return float(n @ np.asarray(surface.point_m)), surface.vector_to_surface(p_world)


def compute_metrics(log, scenario, *, nmpc, robot, mode: str, feedback: str, seed: int,
                    admittance=None, surface=None) -> dict:
    """The metrics.json object of one run (issue 5 keys first, extras beside them).

    ``admittance`` (the cascaded run's outer-loop parameters) and ``surface`` (the wall's
    SurfaceParams; its offset y_S . point is reported as ``wall_normal_m`` when given, else only
    for the compliance controllers) default to config/controllers.yaml and the scenario's world.  Contact forces are
    in F_S already; F_W positions are rotated into F_S (not when R_S = I)."""
    dt = nmpc.T_s
    sim_time = float(len(log.t) * dt)
    solve, misses = solve_time_metrics(log.t_solve_ms, dt)
    failures = int(sum(1 for s in log.status if s != "ok"))
    compliance = scenario_compliance(scenario, nmpc, admittance)
    given = surface is not None  # a given surface's offset is reported for every controller
    if surface is None:
        from aphi.experiments.loop import scenario_world

        surface = scenario_world(scenario).wall
    wall_normal_m, p_des_s = surface_normal_offset(surface, log.p_des)
    if not (given or compliance is not None):
        wall_normal_m = None
    contact = contact_metrics(log.t, log.f_contact_truth, log.f_ref, log.phase, dt=dt,
                              has_force_reference=scenario.has_force_reference, p_des=p_des_s,
                              wall_normal_m=wall_normal_m, compliance=compliance)
    contact["compliance_MDK"] = list(compliance) if compliance is not None else None
    contact["wall_normal_m"] = wall_normal_m
    tracking = tracking_metrics(log.t, log.p_world_ee, log.p_des, log.eta, log.eta_ref, log.phase, surface)
    if scenario.task != "slide":
        tracking["slide_final_error_m"] = None
    counters = {k: int(v) for k, v in dict(log.counters).items()}
    cons = constraint_metrics(log.gamma_cmd, log.u, log.u_lo, log.u_hi, robot.rotors.thrust_min_n,
                              nmpc.thrust_max_n, log.thrust_applied, u_solver=getattr(log, "u_solver", None),
                              gamma_prev=log.gamma_prev, T_s=dt, guard_steps=counters.get("bound_guard"))
    wall = float(log.wall_time_s)
    collision = np.asarray(log.body_collision, dtype=bool) if log.body_collision is not None else np.zeros(0, bool)
    return {
        "metrics_version": METRICS_VERSION,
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
        "counters": counters,
        "overrides": _active_overrides(),
        "feasibility": _feasibility(scenario, robot, nmpc, compliance),
        **predictive_metrics(log, nmpc, surface),
    }


def predictive_metrics(log, nmpc, surface) -> dict:
    """``options`` (which issue-13 friction / interaction-constraint options were on) and, with any on,
    ``predictive`` (aphi/experiments/predictive_report.py)."""
    from aphi.experiments.predictive_report import predictive_block
    from aphi_control.core.predictive_options import options_summary

    options = options_summary(nmpc, surface.friction)
    out = {"options": options}
    if any(options[k] for k in ("friction_prediction", "interaction_constraints", "contact_prediction")):
        out["predictive"] = predictive_block(log, nmpc)
    return out


def _feasibility(scenario, robot, nmpc, compliance) -> dict:
    """The pre-run feasibility report (aphi.feasibility): an infeasible run is marked."""
    from aphi import push_limit
    from aphi.feasibility import for_scenario

    report = for_scenario(scenario, robot, nmpc, compliance)
    limited = push_limit.summary(scenario)
    return report if limited is None else {**report, "push_limited": limited}


def _active_overrides() -> dict:
    """The ``-p`` overrides in force (aphi.overrides), as metrics.json lists them."""
    from aphi import overrides

    return overrides.active()
