"""Predicted against measured contact force (issue 13, item 5): the NMPC's normal contact force one
shooting interval ahead against the ground truth, for runs with the contact prediction on.

:class:`PredictedForceObserver` is a :class:`~aphi.harness.ClosedLoop` observer: before each step
at t_k it reads the controller's shifted iterate, whose stage 1 is the prediction for t_k + T_st
made at t_(k-1): f_n,pred = -(f_c,y + the predicted impact force, F_S) of that stage (N, > 0 when
the wall pushes the tool back).  :func:`plot_predicted_force` draws it against the truth.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

FIGURE = "predicted_contact_force.png"
NORMAL_AXIS = 1


def _nmpc(controller):
    """The NmpcController inside the loop's controller (supervisor -> faults -> NMPC; cascaded: inner)."""
    obj = controller
    for _ in range(6):
        if hasattr(obj, "rti"):
            return obj
        obj = getattr(obj, "controller", None) or getattr(obj, "inner", None)
        if obj is None:
            break
    raise TypeError(f"no NmpcController inside {type(controller).__name__}")


class PredictedForceObserver:
    """Records (t_k + T_st, predicted f_n) before every step (see module doc)."""

    def __init__(self, T_st: float) -> None:
        self.T_st = T_st
        self.t: list[float] = []
        self.f_n: list[float] = []

    def __call__(self, loop, t: float, inp) -> None:  # noqa: ARG002 - the observer signature
        ctl = _nmpc(loop.controller)
        if not ctl.rti.initialized or not ctl.rti.layout.has_force:
            return
        L = ctl.rti.layout
        x1 = ctl.rti.X[1]
        f = float(x1[L.FC][NORMAL_AXIS])
        if ctl._contact is not None:
            f += float(ctl._contact.impact_force_np(x1[L.P], x1[L.V])[NORMAL_AXIS])
        self.t.append(float(t) + self.T_st)
        self.f_n.append(-f)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.t), np.array(self.f_n)


def plot_predicted_force(t, f_contact_truth, t_pred, f_pred_n, path: str | Path, *, title: str,
                         t_first_contact: float | None = None) -> Path:
    """Figure: truth f_n = -f_c,y (F_S) and the prediction; a zoom on the touchdown when known."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(t, dtype=float)
    f_n = -np.asarray(f_contact_truth, dtype=float)[:, NORMAL_AXIS]
    fig, axes = plt.subplots(1, 2 if t_first_contact is not None else 1, figsize=(11, 3.6), squeeze=False)
    spans = [(t[0], t[-1])]
    if t_first_contact is not None:
        spans.append((t_first_contact - 1.0, t_first_contact + 1.0))
    for ax, (a, b) in zip(axes[0], spans):
        m, mp = (t >= a) & (t <= b), (np.asarray(t_pred) >= a) & (np.asarray(t_pred) <= b)
        ax.plot(t[m], f_n[m], lw=1.0, label="measured f_n (truth)")
        ax.plot(np.asarray(t_pred)[mp], np.asarray(f_pred_n)[mp], lw=1.0, ls="--", label="predicted f_n (t + T_st)")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("normal force (N)")
        ax.grid(alpha=0.3)
    axes[0][0].set_title(title, fontsize=9)
    if t_first_contact is not None:
        axes[0][1].set_title("touchdown", fontsize=9)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
