"""Thesis-style figures (matplotlib, Agg backend, PNG).

- :func:`plot_run`: the layout of Figs. 5.4/5.10: position, orientation, linear and angular
  velocity against their references, rotor thrusts with their limits, contact forces with the
  force reference; the push phase shaded red, the slide phase green.
- :func:`plot_inputs`: the control inputs u = gamma_dot per rotor against their time-varying
  limits (Figs. 5.6/5.13).
- :func:`plot_solve_times`: the solve-time box plots of Fig. 4.3 (push and push-and-slide per
  controller, the slide boxes highlighted).
- :func:`plot_horizon_study`: the Fig. 4.4 panels: the normal force for T_st in {0.05, 0.1} s
  (N = 10) and for N in {5, 10, 15} (T_st = 0.1 s).

The per-run functions take a :class:`RunSeries` (saved next to metrics.json as series.npz, so
the campaign can aggregate runs made in other processes).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PHASE_COLORS = {"push": "tab:red", "slide": "tab:green"}
AXIS_COLORS = ("tab:blue", "tab:orange", "tab:green")
ROTOR_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
SHADE_ALPHA = 0.12
DPI = 110

_ARRAYS = ("t", "p_world_ee", "p_des", "p_ref", "v_world_ee", "v_ref", "eta", "eta_ref", "omega_body",
           "thrust_applied", "gamma_cmd", "u", "u_lo", "u_hi", "f_contact_truth", "f_ref", "t_solve_ms", "kappa")


@dataclass
class RunSeries:
    """The time series of one run that the figures need (arrays per control step)."""

    t: np.ndarray
    p_world_ee: np.ndarray
    p_des: np.ndarray
    p_ref: np.ndarray
    v_world_ee: np.ndarray
    v_ref: np.ndarray
    eta: np.ndarray
    eta_ref: np.ndarray
    omega_body: np.ndarray
    thrust_applied: np.ndarray
    gamma_cmd: np.ndarray
    u: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    f_contact_truth: np.ndarray
    f_ref: np.ndarray
    t_solve_ms: np.ndarray
    kappa: np.ndarray
    phase: list
    f_disturbance: np.ndarray | None = None
    """(K, 3) N F_W, the external force on the body (ground truth; None: the run had none)."""
    d_estimate: np.ndarray | None = None
    """(K, 6) the disturbance observer's estimate [force N F_W, torque N m F_B] (None: observer off)."""

    @staticmethod
    def from_log(log) -> "RunSeries":
        fd, de = getattr(log, "f_disturbance", None), getattr(log, "d_estimate", None)
        return RunSeries(**{k: np.asarray(getattr(log, k)) for k in _ARRAYS}, phase=list(log.phase),
                         f_disturbance=None if fd is None else np.asarray(fd),
                         d_estimate=None if de is None else np.asarray(de))

    def save(self, path: str | Path) -> None:
        names = sorted(set(self.phase))
        codes = np.array([names.index(p) for p in self.phase], dtype=np.int8)
        extra = {k: v.astype(np.float32) for k, v in (("f_disturbance", self.f_disturbance),
                                                      ("d_estimate", self.d_estimate)) if v is not None}
        np.savez_compressed(path, phase_names=np.array(names), phase_codes=codes,
                            **{k: getattr(self, k).astype(np.float32) for k in _ARRAYS}, **extra)

    @staticmethod
    def load(path: str | Path) -> "RunSeries":
        with np.load(path) as z:
            names = [str(n) for n in z["phase_names"]]
            phase = [names[c] for c in z["phase_codes"]]
            fd = z["f_disturbance"].astype(float) if "f_disturbance" in z.files else None
            de = z["d_estimate"].astype(float) if "d_estimate" in z.files else None
            return RunSeries(**{k: z[k].astype(float) for k in _ARRAYS}, phase=phase, f_disturbance=fd, d_estimate=de)


def phase_spans(t: np.ndarray, phase: Sequence[str]) -> list[tuple[float, float, str]]:
    """(t_start, t_end, name) of every run of equal phase labels."""
    out = []
    if len(phase) == 0:
        return out
    start = 0
    for k in range(1, len(phase) + 1):
        if k == len(phase) or phase[k] != phase[start]:
            t_end = t[k] if k < len(phase) else t[-1]
            out.append((float(t[start]), float(t_end), phase[start]))
            start = k
    return out


def _shade(ax, spans) -> None:
    for t0, t1, name in spans:
        if name in PHASE_COLORS:
            ax.axvspan(t0, t1, color=PHASE_COLORS[name], alpha=SHADE_ALPHA, lw=0)


def _triple(ax, t, y, y_ref, labels, unit, y_ref2=None) -> None:
    for i in range(3):
        ax.plot(t, y[:, i], color=AXIS_COLORS[i], lw=1.1, label=labels[i])
        if y_ref is not None:
            ax.plot(t, y_ref[:, i], color=AXIS_COLORS[i], lw=0.9, ls="--")
        if y_ref2 is not None:
            ax.plot(t, y_ref2[:, i], color=AXIS_COLORS[i], lw=0.8, ls=":")
    ax.set_ylabel(unit)
    ax.legend(loc="upper left", ncol=3, fontsize=7, frameon=False)
    ax.grid(alpha=0.3)


def plot_run(series: RunSeries, path: str | Path, *, title: str, controller: str, thrust_min_n: float,
             thrust_max_n: float, has_force_reference: bool) -> int:
    """Figs. 5.4/5.10 layout, six stacked panels (a seventh, the disturbance force in F_W, when the run
    had one: ground truth); returns the number of panels drawn."""
    s = series
    t = s.t
    spans = phase_spans(t, s.phase)
    disturbed = s.f_disturbance is not None or s.d_estimate is not None
    fig, axes = plt.subplots(7 if disturbed else 6, 1, figsize=(9, 17.5 if disturbed else 15), sharex=True)
    cascaded = controller == "cascaded"
    _triple(axes[0], t, s.p_world_ee, s.p_des, ("$p_x$", "$p_y$", "$p_z$"), "position (m)",
            s.p_ref if cascaded else None)
    axes[0].set_title("position (dashed: desired" + (", dotted: admittance-modified reference)" if cascaded else ")"),
                      fontsize=9)
    _triple(axes[1], t, np.degrees(s.eta), np.degrees(s.eta_ref), (r"$\phi$", r"$\theta$", r"$\psi$"),
            "orientation (deg)")
    _triple(axes[2], t, s.v_world_ee, s.v_ref, (r"$\dot p_x$", r"$\dot p_y$", r"$\dot p_z$"), "lin. vel. (m/s)")
    _triple(axes[3], t, s.omega_body, np.zeros_like(s.omega_body), (r"$\omega_x$", r"$\omega_y$", r"$\omega_z$"),
            "ang. vel. (rad/s)")
    ax = axes[4]
    for i in range(s.thrust_applied.shape[1]):
        ax.plot(t, s.thrust_applied[:, i], color=ROTOR_COLORS[i], lw=1.0, label=rf"$\gamma_{i + 1}$")
    ax.axhline(thrust_min_n, color="k", ls="--", lw=0.8)
    ax.axhline(thrust_max_n, color="k", ls="--", lw=0.8)
    ax.set_ylabel("thrust (N)")
    ax.legend(loc="upper left", ncol=6, fontsize=7, frameon=False)
    ax.grid(alpha=0.3)
    ax = axes[5]
    for i, lab in enumerate(("$f_x$", "$f_y$", "$f_z$")):
        ax.plot(t, s.f_contact_truth[:, i], color=AXIS_COLORS[i], lw=1.1, label=lab)
    if has_force_reference:
        active = s.kappa > 0
        fr = np.where(active, s.f_ref[:, 1], np.nan)
        ax.plot(t, fr, color=AXIS_COLORS[1], ls="--", lw=1.0, label="$f_{r,y}$ (contact mode)")
    ax.set_ylabel("contact force (N)")
    ax.set_xlabel("time (s)")
    ax.legend(loc="lower left", ncol=4, fontsize=7, frameon=False)
    ax.grid(alpha=0.3)
    if disturbed:
        _disturbance_panel(axes[6], t, s.f_disturbance, s.d_estimate)
        ax.set_xlabel("")
    for a in axes:
        _shade(a, spans)
    axes[-1].set_xlim(t[0], t[-1])
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    n = len(fig.axes)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return n


def _disturbance_panel(ax, t, f_world, d_estimate=None) -> None:
    """The external force on the body (N, F_W; ground truth, no controller sees it; solid) and the
    disturbance observer's force estimate (dashed), whichever the run has."""
    for i, lab in enumerate(("$d_x$", "$d_y$", "$d_z$")):
        if f_world is not None:
            ax.plot(t, f_world[:, i], color=AXIS_COLORS[i], lw=1.0, label=lab)
        if d_estimate is not None:
            ax.plot(t, d_estimate[:, i], color=AXIS_COLORS[i], lw=0.9, ls="--", label=r"$\hat d_" + "xyz"[i] + "$")
    ax.set_ylabel("disturbance (N, F_W)")
    ax.set_xlabel("time (s)")
    ax.legend(loc="upper left", ncol=3, fontsize=7, frameon=False)
    ax.grid(alpha=0.3)


def plot_inputs(series: RunSeries, path: str | Path, *, title: str) -> int:
    """Figs. 5.6/5.13 layout: u_i = gamma_dot_i with its time-varying bounds; returns the panel count."""
    s = series
    t = s.t
    spans = phase_spans(t, s.phase)
    n_rot = s.u.shape[1]
    fig, axes = plt.subplots(n_rot // 2, 2, figsize=(11, 8), sharex=True)
    for i, ax in enumerate(axes.T.ravel()):
        ax.plot(t, s.u[:, i], color=ROTOR_COLORS[i], lw=0.9, label=rf"$\dot\gamma_{i + 1}$")
        ax.plot(t, s.u_lo[:, i], color="k", ls="--", lw=0.7)
        ax.plot(t, s.u_hi[:, i], color="k", ls="--", lw=0.7)
        ax.set_ylabel(rf"$\dot\gamma_{i + 1}$ (N/s)")
        ax.grid(alpha=0.3)
        _shade(ax, spans)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].set_xlim(t[0], t[-1])
    fig.suptitle(title + " - control inputs and their limits (dashed)", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    n = len(fig.axes)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return n


def plot_solve_times(samples: Mapping[tuple[str, str], np.ndarray], path: str | Path, *, T_s_ms: float,
                     controllers: Sequence[str] = ("cascaded", "impedance", "hybrid")) -> int:
    """Fig. 4.3: box plots of T_solv per controller, push and push-and-slide (highlighted)."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    data, labels, colors = [], [], []
    for c in controllers:
        for task in ("push", "slide"):
            x = samples.get((c, task))
            if x is None or not len(x):
                continue
            data.append(np.asarray(x, dtype=float))
            labels.append(f"{c}\n{'push-and-slide' if task == 'slide' else 'push'}")
            colors.append("#c8e6c9" if task == "slide" else "#e3f2fd")
    if data:
        bp = ax.boxplot(data, showfliers=True, patch_artist=True, whis=1.5,
                        flierprops={"markersize": 2, "alpha": 0.4})
        for patch, col in zip(bp["boxes"], colors):
            patch.set_facecolor(col)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
        top = 1.25 * T_s_ms  # as the thesis: the axis ends at 5 ms, outliers beyond are counted
        over = sum(int(np.sum(d > T_s_ms)) for d in data)
        cut = sum(int(np.sum(d > top)) for d in data)
        total = sum(len(d) for d in data)
        ax.set_ylim(0, top)
        ax.axhline(T_s_ms, color="tab:red", ls="--", lw=0.8, label=f"T_s = {T_s_ms:g} ms")
        ax.legend(fontsize=8)
        ax.set_title(f"NMPC solve time per control step: {over} of {total} steps > T_s = {T_s_ms:g} ms, "
                     f"{cut} above {top:g} ms not shown", fontsize=9)
    ax.set_ylabel(r"$T_{solv}$ (ms)")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return 1


def plot_horizon_study(panel_a: Mapping[str, RunSeries], panel_b: Mapping[str, RunSeries], path: str | Path,
                       *, t_window: tuple[float, float] | None = None) -> int:
    """Fig. 4.4: normal force f_c,y with f_r,y; (a) T_st variants, (b) N variants (label -> series)."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    refs = [float(np.min(s.f_ref[:, 1])) for panel in (panel_a, panel_b) for s in panel.values()]
    f_lo = min(refs) if refs else -1.0
    for ax, panel, title in ((axes[0], panel_a, r"(a) N = 10, varying $T_{st}$"),
                             (axes[1], panel_b, r"(b) $T_{st}$ = 0.1 s, varying N")):
        ref_drawn = False
        for label, s in panel.items():
            ax.plot(s.t, s.f_contact_truth[:, 1], lw=1.0, label=label)
            if not ref_drawn:
                fr = np.where(s.kappa > 0, s.f_ref[:, 1], np.nan)
                ax.plot(s.t, fr, color="k", ls="--", lw=0.9, label="$f_{r,y}$ (contact mode)")
                ref_drawn = True
        if t_window is not None:
            ax.set_xlim(*t_window)
        ax.set_ylim(1.6 * f_lo - 0.5, 1.0)  # the collision impulses of the first touch go off the axis
        ax.set_title(title + " (impact spikes clipped)", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[0].set_ylabel("$f_{c,y}$ (N)")
    fig.suptitle("NMPC hybrid, -10 N push: normal force against the prediction horizon (Fig. 4.4)", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return 2


def run_figures(series: RunSeries, fig_dir: str | Path, *, scenario, thrust_min_n: float,
                thrust_max_n: float) -> list[Path]:
    """Both per-run figures into ``fig_dir``; returns their paths."""
    d = Path(fig_dir)
    d.mkdir(parents=True, exist_ok=True)
    title = f"{scenario.name}: {scenario.description}" if scenario.description else scenario.name
    p1 = d / f"{scenario.name}_states.png"
    p2 = d / f"{scenario.name}_inputs.png"
    plot_run(series, p1, title=title, controller=scenario.controller, thrust_min_n=thrust_min_n,
             thrust_max_n=thrust_max_n, has_force_reference=scenario.has_force_reference)
    plot_inputs(series, p2, title=scenario.name)
    return [p1, p2]
