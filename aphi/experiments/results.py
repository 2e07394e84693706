"""What a run writes: JSON without NaN, and the metrics, series and figures of one run."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from aphi.scenario import Scenario


def _json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x)}")


def _clean(x):
    """NaN/inf -> None, recursively (JSON has no NaN)."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (float, np.floating)) and not math.isfinite(float(x)):
        return None
    return x


def write_json(obj, path: str | Path) -> None:
    Path(path).write_text(json.dumps(_clean(obj), indent=2, default=_json_default) + "\n")


def write_outputs(metrics: dict, log, out: Path, scenario: Scenario, robot, nmpc, figures: bool = True) -> None:
    """DIR/series.npz, DIR/figures/*.png (listed in metrics["figures"]) and DIR/metrics.json of a run."""
    from aphi.experiments.figures import RunSeries, run_figures

    series = RunSeries.from_log(log)
    series.save(out / "series.npz")
    if figures:
        paths = run_figures(series, out / "figures", scenario=scenario, thrust_min_n=robot.rotors.thrust_min_n,
                            thrust_max_n=nmpc.thrust_max_n)
        metrics["figures"] = [str(p) for p in paths]
        if getattr(log, "f_contact_pred", None) is not None:  # issue 13 options: predicted vs measured force
            from aphi.experiments.predictive_report import plot_predicted_force

            metrics["figures"].append(str(plot_predicted_force(log, out / "figures", scenario.name, nmpc.T_st)))
    write_json(metrics, out / "metrics.json")


