"""The simulator's record of the ground truth of every control period, and its file (npz).

The graph's lossless record of what happened: the simulator writes it when it stops
(``sim.truth_log``), beside the recording, whose ground-truth topics are best effort.  Rows are
the periods t_k = k T_s in order, t = 0 first; a state that became non-finite is kept as it is.

Arrays (K rows): ``t_ns`` (int64, ns), ``p_world_body`` (K, 3) m and ``q_world_body`` (K, 4)
[w, x, y, z] of the CoM in F_W, ``v_world_body`` (K, 3) m/s in F_W, ``omega_body`` (K, 3) rad/s
in F_B, ``f_contact_surface`` (K, 3) N on the robot in F_S, ``thrust_n`` (K, n) N applied over the
step ending at t_k, ``body_collision`` (K,) bool: a main-body contact in the physics steps of the
period ending at t_k.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

TRUTH_LOG_FILE = "truth.npz"
"""Its name beside a graph run's recording (DIR/run.mcap, DIR/truth.npz)."""
FIELDS = ("p_world_body", "q_world_body", "v_world_body", "omega_body", "f_contact_surface", "thrust_n")


class TruthLog:
    """Ground truth of every period, appended as the simulator publishes it."""

    def __init__(self) -> None:
        self.t_ns: list[int] = []
        self.rows: dict[str, list[np.ndarray]] = {k: [] for k in FIELDS}
        self.body_collision: list[bool] = []

    def __len__(self) -> int:
        return len(self.t_ns)

    def append(self, t_ns: int, truth, collided: bool) -> None:
        """One period: its time (ns), the ``GroundTruth`` at it, and whether the body collided in it."""
        self.t_ns.append(int(t_ns))
        for k in FIELDS:
            self.rows[k].append(np.array(getattr(truth, k), dtype=float))
        self.body_collision.append(bool(collided))

    def save(self, path: str | os.PathLike) -> Path:
        """Write the npz atomically (a reader never sees half a file)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".part")
        arrays = {k: np.array(v, dtype=float).reshape(len(self), -1) for k, v in self.rows.items()}
        with open(tmp, "wb") as f:
            np.savez(f, t_ns=np.array(self.t_ns, dtype=np.int64),
                     body_collision=np.array(self.body_collision, dtype=bool), **arrays)
        os.replace(tmp, path)
        return path


def load_truth_log(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The arrays of a truth log file (see the module doc); ValueError if a field is missing."""
    with np.load(path) as z:
        out = {k: z[k] for k in z.files}
    missing = [k for k in ("t_ns", "body_collision", *FIELDS) if k not in out]
    if missing:
        raise ValueError(f"{path}: truth log without {missing}")
    return out
