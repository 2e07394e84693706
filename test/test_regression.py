"""Golden regression suite (aphi/experiments/golden.py) and the mutations it must catch.

The twelve golden runs (controller x push / slide x low / high wall, estimated feedback, seed 0,
9-10 s simulated) against test/data/golden_runs.json with the keys and relative tolerances of
``golden.KEYS``; the stored file changes only through ``aphi golden --update``.

Mutation tests: each applies one defect to the closed loop of the golden run(s) it must be
caught on and asserts that the regression check fails there (and that the unmutated run
passes).  The force and delay mutations wrap the controller the loop calls (``step(inp, ref)``
with ``inp.f_contact_surface`` the measured F_S force, N); the weight and damping mutations go
through the scenario's weight override and the admittance parameters.  Measured margins (the
largest |new - old| / tolerance of the catching run, seed 0): force delay 20 ms 16x (overshoot),
force gain +5 % 19x, force bias 0.05 N 4.8x (force RMSE), Q_f x 0.3 6.3x (hybrid_slide_high force
RMSE), Q_f x 3 14x (overshoot), admittance D x 0.5 11x (mean force), loop delay 20 ms 18x
(cascaded) and 30x (impedance) (settling RMSE).
"""
from __future__ import annotations

import collections
import dataclasses
import functools
import json

import numpy as np
import pytest

from aphi.experiments import golden as G
from aphi_control.core.nmpc_config import WEIGHT_GROUPS, load_admittance, load_nmpc

T_S = 0.004
DELAY_STEPS = round(0.020 / T_S)  # 20 ms: 5 control steps


@functools.lru_cache(maxsize=None)
def _unmutated(name: str) -> dict:
    return G.pick(G.run_golden(name))


@pytest.fixture(scope="module")
def stored():
    return G.load_golden()


def _regressions(name: str, got: dict, stored: dict) -> list[dict]:
    return G.regressions(got, stored[name])


@pytest.mark.parametrize("name", G.RUNS)
def test_golden_run_matches_stored(name, stored):
    rows = G.compare(_unmutated(name), stored[name])
    assert all(r["ok"] for r in rows), "\n".join(G.table(name, rows))


def test_every_golden_run_has_contact_and_no_solver_trouble(stored):
    """The stored runs are what they claim to be: each touches the wall and establishes contact."""
    assert set(stored) == set(G.RUNS)
    for name, v in stored.items():
        assert v["first_contact_s"] is not None and v["contact_established_s"] is not None, name
        assert v["mean_normal_force_N"] > 2.0, name


# --------------------------------------------------------------------------- the check itself


def test_compare_relative_tolerance_floor_counts_and_nulls():
    old = {k.name: None for k in G.KEYS}
    old.update(mean_normal_force_N=4.0, losses=0, force_ss_error_N=0.001)
    same = dict(old)
    assert not G.regressions(same, old)
    assert not G.regressions({**old, "mean_normal_force_N": 4.0 * 1.0099}, old)       # inside 1 %
    assert [r["key"] for r in G.regressions({**old, "mean_normal_force_N": 4.0 * 1.011}, old)] == [
        "mean_normal_force_N"]
    assert not G.regressions({**old, "force_ss_error_N": 0.019}, old)                 # the 0.02 N floor
    assert G.regressions({**old, "force_ss_error_N": 0.03}, old)
    assert G.regressions({**old, "losses": 1}, old)                                   # counts: equal
    assert G.regressions({**old, "touchdown_bounces": 0}, old)                        # null vs value
    assert G.regressions({**old, "mean_normal_force_N": float("nan")}, old)


def test_golden_command_checks_and_updates_only_on_request(tmp_path, monkeypatch, capsys):
    """``aphi golden`` prints old and new numbers, exits 1 on a regression without touching the
    file; ``--update`` rewrites it (the simulation replaced by fixed metrics here)."""
    name = "hybrid_push_low"
    values = {k.name: None for k in G.KEYS}
    values.update(first_contact_s=3.248, mean_normal_force_N=4.0, losses=0)
    metrics = {"contact": {k: values[k] for k in ("first_contact_s", "mean_normal_force_N", "losses")}}
    monkeypatch.setattr(G, "run_golden", lambda n, **kw: metrics)
    path = tmp_path / "golden.json"
    stale = {**values, "mean_normal_force_N": 3.5}
    path.write_text(json.dumps({"metrics_version": G.METRICS_VERSION, "runs": {name: stale}}))
    assert G.main(["--runs", name, "--file", str(path)]) == 1
    out = capsys.readouterr().out
    assert "mean_normal_force_N" in out and "3.5" in out and "4" in out and "REGRESSION" in out
    assert json.loads(path.read_text())["runs"][name]["mean_normal_force_N"] == 3.5
    assert G.main(["--runs", name, "--file", str(path), "--update"]) == 0
    assert "old          3.5" in capsys.readouterr().out
    assert json.loads(path.read_text())["runs"][name]["mean_normal_force_N"] == 4.0
    assert G.main(["--runs", name, "--file", str(path)]) == 0
    path.write_text(json.dumps({"metrics_version": G.METRICS_VERSION - 1, "runs": {}}))
    assert G.main(["--runs", name, "--file", str(path)]) == 2
    assert "metrics_version" in capsys.readouterr().err
    assert G.main(["--runs", "nope"]) == 2


# --------------------------------------------------------------------------- mutations


class _Mutated:
    """The loop's controller with its input rewritten by ``fn(inp) -> inp`` before each step."""

    def __init__(self, inner, fn):
        self._inner, self._fn = inner, fn

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def step(self, inp, ref):
        return self._inner.step(self._fn(inp), ref)


def _force_delay(steps: int):
    def wrap(controller):
        queue = collections.deque([np.zeros(3)] * steps)

        def fn(inp):
            queue.append(inp.f_contact_surface.copy())
            return dataclasses.replace(inp, f_contact_surface=queue.popleft())
        return _Mutated(controller, fn)
    return wrap


def _loop_delay(steps: int):
    """The whole measurement (state and force) ``steps`` control steps old."""
    def wrap(controller):
        queue = collections.deque()

        def fn(inp):
            queue.append(inp)
            return queue[0] if len(queue) <= steps else queue.popleft()
        return _Mutated(controller, fn)
    return wrap


def _force_gain(gain: float):
    return lambda c: _Mutated(c, lambda inp: dataclasses.replace(inp, f_contact_surface=inp.f_contact_surface * gain))


def _force_bias(bias_y_n: float):
    b = np.array([0.0, bias_y_n, 0.0])
    return lambda c: _Mutated(c, lambda inp: dataclasses.replace(inp, f_contact_surface=inp.f_contact_surface + b))


def _force_weight(scale: float):
    """Q_f times ``scale`` through the scenario's weight override (hybrid)."""
    def hook(s):
        i = 3 * WEIGHT_GROUPS["hybrid"].index("force")
        current = dict(s.weights).get("force", load_nmpc(controller="hybrid").weights[i:i + 3])
        others = tuple((g, v) for g, v in s.weights if g != "force")
        return dataclasses.replace(s, weights=others + (("force", tuple(scale * w for w in current)),))
    return hook


def _assert_caught(name: str, stored: dict, **mutation):
    assert not _regressions(name, _unmutated(name), stored), f"{name} fails unmutated"
    got = G.pick(G.run_golden(name, **mutation))
    bad = _regressions(name, got, stored)
    assert bad, f"mutation {mutation} not caught on {name}:\n" + "\n".join(G.table(name, G.compare(got, stored[name])))


def test_force_feedback_delay_20ms_is_caught(stored):
    _assert_caught("hybrid_push_low", stored, wrap_controller=_force_delay(DELAY_STEPS))


def test_force_gain_error_5_percent_is_caught(stored):
    _assert_caught("hybrid_push_low", stored, wrap_controller=_force_gain(1.05))


def test_force_bias_0_05N_is_caught(stored):
    _assert_caught("hybrid_push_low", stored, wrap_controller=_force_bias(0.05))


def test_force_weight_x0_3_is_caught(stored):
    _assert_caught("hybrid_slide_high", stored, scenario_hook=_force_weight(0.3))


def test_force_weight_x3_is_caught(stored):
    _assert_caught("hybrid_push_low", stored, scenario_hook=_force_weight(3.0))


def test_admittance_damping_x0_5_is_caught(stored):
    adm = load_admittance()
    _assert_caught("cascaded_push_low", stored,
                   admittance=dataclasses.replace(adm, damping=tuple(0.5 * d for d in adm.damping)))


@pytest.mark.parametrize("controller", ["cascaded", "impedance"])
def test_loop_delay_20ms_is_caught(controller, stored):
    _assert_caught(f"{controller}_push_low", stored, wrap_controller=_loop_delay(DELAY_STEPS))
