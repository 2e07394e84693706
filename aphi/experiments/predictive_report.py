"""Metrics and figure of the issue-13 options of items 3-4 (friction prediction, interaction constraints).

- :func:`predictive_block`: metrics.json ``predictive``: the model's contact force one shooting
  interval ahead against the measured (ground-truth) force then, and the measured normal force
  against the interaction constraints' floor and ceiling in contact mode after contact is established
  (the floor as the controller applies it: min(floor, f_r,n) where the hybrid's reference pushes,
  from the first time the measured force reached it: the rise after the touch is not a violation);
- :func:`plot_predicted_force`: the figure ``<scenario>_predicted_force.png`` (normal and tangential
  force, measured vs predicted), its arrays beside it in ``predicted_force.npz``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

#: Contact is established once the measured normal force stayed above this for ESTABLISHED_S (N, s).
CONTACT_N = 0.05
ESTABLISHED_S = 0.2


def _shifted(t: np.ndarray, f_pred: np.ndarray, T_st: float) -> tuple[np.ndarray, np.ndarray]:
    """(indices k, indices j) with t[j] the first time >= t[k] + T_st (the predicted stage's time)."""
    j = np.searchsorted(t, t + T_st - 1e-9)
    k = np.arange(len(t))
    keep = (j < len(t)) & np.isfinite(f_pred).all(axis=1)
    return k[keep], j[keep]


def _established(t, f_n, dt) -> int | None:
    on = f_n > CONTACT_N
    need = int(round(ESTABLISHED_S / dt))
    run = 0
    for i, c in enumerate(on):
        run = run + 1 if c else 0
        if run >= need:
            return i - need + 1
    return None


def _floor(log, f_n, mask, floor_n: float, controller: str) -> np.ndarray:
    """(T,) the force floor per sample (N; -inf where it does not apply): ``floor_n`` (the hybrid's:
    min(floor_n, f_r,n), none where f_r,n <= 0, as :meth:`InteractionConstraints.floor`) on ``mask``
    from the first sample with f_n at or above it."""
    out = np.full(len(f_n), -np.inf)
    if floor_n <= 0.0:
        return out
    fl = np.full(len(f_n), floor_n)
    if controller == "hybrid":
        fl = np.minimum(fl, -np.asarray(log.f_ref)[:, 1])
        fl[fl <= 0.0] = -np.inf
    reached = np.flatnonzero(mask & (f_n >= fl))
    if reached.size:
        sel = mask.copy()
        sel[:reached[0]] = False
        out[sel] = fl[sel]
    return out


def predictive_block(log, nmpc) -> dict:
    """The ``predictive`` metrics (see the module doc); forces in F_S, the normal force f_n = -f_y (N)."""
    t = np.asarray(log.t)
    f_true = np.asarray(log.f_contact_truth)
    out: dict = {}
    pred = getattr(log, "f_contact_pred", None)
    kappa = np.asarray(log.kappa)
    if pred is not None:
        k, j = _shifted(t, pred, nmpc.T_st)
        contact = (kappa[k] == 1) & (-f_true[j, 1] > CONTACT_N)
        if contact.any():
            e = pred[k][contact] - f_true[j][contact]
            out["predicted_normal_force_rmse_N"] = float(np.sqrt(np.mean(e[:, 1] ** 2)))
            out["predicted_tangential_force_rmse_N"] = float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 2] ** 2)))
            out["prediction_horizon_s"] = nmpc.T_st
    ic = nmpc.interaction
    if ic.enabled:
        f_n = -f_true[:, 1]
        i0 = _established(t, f_n, nmpc.T_s)
        mask = np.zeros(len(t), dtype=bool)
        if i0 is not None:
            mask[i0:] = kappa[i0:] == 1
        out["normal_force_min_N"] = ic.normal_force_min_n
        out["normal_force_max_N"] = ic.normal_force_max_n
        floor = _floor(log, f_n, mask, ic.normal_force_min_n, nmpc.controller)
        if mask.any():
            out["measured_normal_force_in_contact_min_N"] = float(f_n[mask].min())
            out["measured_normal_force_in_contact_max_N"] = float(f_n[mask].max())
            out["floor_violation_max_N"] = max(0.0, float(np.max(floor - f_n, initial=0.0)))
            out["ceiling_violation_max_N"] = max(0.0, float((f_n[mask] - ic.normal_force_max_n).max()))
        if pred is not None:
            pm = np.isfinite(pred[:, 1]) & mask
            if pm.any():
                pn = -pred[pm, 1]
                out["predicted_bound_violation_max_N"] = max(
                    0.0, float(np.maximum(floor[pm] - pn, pn - ic.normal_force_max_n).max()))
    return out


def plot_predicted_force(log, out_dir: str | Path, name: str, T_st: float) -> Path:
    """``<name>_predicted_force.png`` in ``out_dir``: measured (truth) vs predicted contact force (the
    prediction drawn at the time it predicts, t + T_st)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t = np.asarray(log.t)
    f_true = np.asarray(log.f_contact_truth)
    pred = np.asarray(log.f_contact_pred)
    np.savez_compressed(out_dir.parent / "predicted_force.npz", t=t.astype(np.float32),
                        f_contact_pred=pred.astype(np.float32), f_contact_truth=f_true.astype(np.float32))
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axes[0].plot(t, -f_true[:, 1], lw=1.0, label="measured (truth) $f_n$")
    axes[0].plot(t + T_st, -pred[:, 1], lw=0.9, ls="--", label="predicted $f_n$ (stage 1, at $t + T_{st}$)")
    axes[0].set_ylabel("normal force (N)")
    axes[1].plot(t, f_true[:, 0], lw=1.0, label="measured $f_{x_S}$")
    axes[1].plot(t + T_st, pred[:, 0], lw=0.9, ls="--", label="predicted $f_{x_S}$ (model friction)")
    axes[1].plot(t, f_true[:, 2], lw=1.0, label="measured $f_{z_S}$")
    axes[1].plot(t + T_st, pred[:, 2], lw=0.9, ls="--", label="predicted $f_{z_S}$")
    axes[1].set_ylabel("tangential force (N)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=7, frameon=False)
    axes[0].set_title(f"{name}: contact force, measured vs predicted (F_S)", fontsize=9)
    path = out_dir / f"{name}_predicted_force.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
