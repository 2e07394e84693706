"""The nmpc node's per-step solver records on ``/aphi/nmpc/steps`` (layout in aphi_msgs_doc/topics.yaml).

One row per control step: the fields of the topic's ``layout.fields``, the strings (status,
fallback, supervisor mode) as indices into ``layout.codes``.  :func:`step_row` encodes a step
(the nmpc node), :func:`decode` reads rows back (the recording's reader); a status the table does
not know is an error, never a silent code.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from aphi_msgs_doc.contract import CONTRACT, TOPICS

LAYOUT = CONTRACT.layout(TOPICS.nmpc_steps)
FIELDS: tuple[str, ...] = tuple(LAYOUT["fields"])
"""Column names, in order."""
CODES: dict[str, tuple[str, ...]] = {k: tuple(v) for k, v in LAYOUT["codes"].items()}
"""{column: the strings its integer codes stand for}."""
_COL = {name: i for i, name in enumerate(FIELDS)}
_U = [_COL[f"u_solver_{i}"] for i in range(1, 7)]


def _code(column: str, value: str) -> float:
    try:
        return float(CODES[column].index(value))
    except ValueError:
        raise ValueError(f"{TOPICS.nmpc_steps}: {column} {value!r} is not in the layout's codes "
                         f"{list(CODES[column])} (aphi_msgs_doc/topics.yaml)") from None


def step_row(t_ns: int, res, mode: str) -> np.ndarray:
    """The row of one step: ``res`` a StepResult (its solve times, QP status and iterations,
    kappa, cost, status, fallback, u_solver), ``mode`` the supervisor's mode."""
    row = np.full(len(FIELDS), np.nan)
    row[_COL["t_s"]] = t_ns * 1e-9
    for name in ("t_solve_ms", "t_lin_ms", "t_qp_ms", "qp_status", "qp_iterations", "kappa", "cost"):
        row[_COL[name]] = float(getattr(res, name))
    row[_COL["status"]] = _code("status", res.status)
    row[_COL["fallback"]] = _code("fallback", res.fallback or "none")
    row[_COL["mode"]] = _code("mode", mode)
    u = getattr(res, "u_solver", None)
    if u is not None:
        row[_U] = np.asarray(u, dtype=float)
    return row


def decode(rows: np.ndarray) -> dict[str, np.ndarray | list]:
    """{column: values} of (n, F) rows; the coded columns as lists of their strings and
    ``u_solver`` as one (n, 6) array (N/s, NaN where not solved)."""
    rows = np.asarray(rows, dtype=float).reshape(-1, len(FIELDS))
    out: dict = {name: rows[:, i] for name, i in _COL.items() if not name.startswith("u_solver_")}
    for column, names in CODES.items():
        out[column] = [_name(column, names, x) for x in rows[:, _COL[column]]]
    out["u_solver"] = rows[:, _U]
    return out


def _name(column: str, names: tuple, x: float) -> str:
    if not math.isfinite(x) or int(x) != x or not 0 <= int(x) < len(names):
        raise ValueError(f"{TOPICS.nmpc_steps}: {column} code {x} outside 0..{len(names) - 1}")
    return names[int(x)]


def units() -> Mapping[str, str]:
    """The documented unit of every column."""
    return LAYOUT["units"]
