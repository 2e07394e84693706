"""The quaternion-against-Euler report (aphi.experiments.attitude_report): one pair and the seed ensemble."""
import json

import pytest

from aphi.experiments import attitude_report as ar


def _metrics(name: str, rmse: float, losses: int) -> dict:
    return {"scenario": name, "solver_failures": 0,
            "contact": {"force_rmse_N": rmse, "losses": losses},
            "tracking": {"attitude_max_deg": 1.0, "slide_final_error_m": None}}


def _campaign(root, runs: dict) -> None:
    for name, (rmse, losses) in runs.items():
        d = root / "runs" / name
        d.mkdir(parents=True)
        (d / "metrics.json").write_text(json.dumps(_metrics(name, rmse, losses)))


def test_one_pair_marks_ratio_and_losses(tmp_path, capsys):
    _campaign(tmp_path / "e", {"a": (1.0, 0), "b": (1.0, 1), "c": (1.0, 2)})
    _campaign(tmp_path / "q", {"a": (1.04, 0), "b": (1.06, 1), "c": (1.0, 3)})
    rows = ar.compare_dirs(tmp_path / "e", tmp_path / "q", 0.05)
    assert [r["within"] for r in rows] == [True, False, False]
    assert ar.main([str(tmp_path / "e"), str(tmp_path / "q")]) == 1
    assert "1/3 runs within" in capsys.readouterr().out


def test_ensemble_judges_the_seed_means_not_each_seed(tmp_path):
    # run "a": every seed differs by 10-20 % and 1 loss, the means agree within 2 % and 0.5 loss;
    # run "b": the quaternion is 30 % higher on every seed.
    e = [{"a": (1.0, 1), "b": (1.0, 0)}, {"a": (2.0, 4), "b": (1.0, 0)}]
    q = [{"a": (1.2, 2), "b": (1.3, 0)}, {"a": (1.74, 4), "b": (1.3, 0)}]
    args = []
    for s in range(2):
        _campaign(tmp_path / f"e{s}", e[s])
        _campaign(tmp_path / f"q{s}", q[s])
        args += [str(tmp_path / f"e{s}"), str(tmp_path / f"q{s}")]
    out = tmp_path / "r.json"
    assert ar.main(args + ["--json", str(out)]) == 1  # "b" fails
    doc = json.loads(out.read_text())
    rows = {r["run"]: r for r in doc["ensemble"]}
    assert rows["a"]["seeds_within"] == 0 and rows["a"]["within"]
    assert rows["a"]["mean_rmse_ratio"] == pytest.approx(1.47 / 1.5)
    assert rows["a"]["losses_quaternion"] == {"mean": 3.0, "min": 2.0, "max": 4.0}
    assert not rows["b"]["within"] and rows["b"]["mean_rmse_ratio"] == pytest.approx(1.3)


def test_odd_folder_count_and_missing_runs_folder_are_refused(tmp_path):
    with pytest.raises(SystemExit):
        ar.main([str(tmp_path)])
    (tmp_path / "q").mkdir()
    with pytest.raises(SystemExit, match="no runs/ folder"):
        ar.main([str(tmp_path / "e"), str(tmp_path / "q")])
