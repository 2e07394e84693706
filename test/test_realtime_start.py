"""Real-time mode's bookkeeping on its own: the warm-up before the wall clock anchors
(aphi_ros/rt_start.py), the per-period accounting (aphi_ros/deadlines.py) and the process
settings' validation (aphi_ros/rt_setup.py).  No timing is asserted: wall times are given."""
from __future__ import annotations

import os

import pytest

from aphi_base.errors import ConfigError
from aphi_base.schema import load_schema
from aphi_ros import rt_setup
from aphi_ros.deadlines import DeadlineLog, distribution_ms
from aphi_ros.rt_start import RealtimeStart

MS = 1_000_000  # ns
T = 4 * MS


def test_warmup_steps_each_period_once_the_chain_has_completed_it():
    st = RealtimeStart(3, T, timeout_s=5.0, first_timeout_s=30.0, need_command=True)
    st.begin(wall=10.0)
    # before the nmpc's first command only the rotorcraft's speeds are waited for
    assert st.missing(0, speeds_complete=False) == ["the rotor speeds of [0.000, 0.004) s (rotorcraft)"]
    assert st.missing(0, speeds_complete=True) == []
    assert st.step(10.01) is False
    st.note_command(4 * MS)  # the nmpc commands from t = 4 ms on: now each period waits for its command
    assert st.missing(8 * MS, True) == ["the command of t = 0.008 s (pom -> nmpc)"]
    st.note_command(8 * MS)
    st.note_command(4 * MS)  # an older stamp does not go back
    assert st.newest_command_ns == 8 * MS and st.missing(8 * MS, True) == []
    assert st.step(10.02) is False and not st.done
    st.note_command(12 * MS)
    assert st.step(10.05) is True and st.done
    assert st.summary() == {"warmup_periods": 3, "warmup_wall_s": pytest.approx(0.05)}


def test_the_last_warmup_period_waits_for_a_command_even_if_none_came():
    st = RealtimeStart(2, T, 5.0, 30.0, need_command=True)
    st.begin(0.0)
    assert st.missing(0, True) == []
    st.step(0.004)
    assert st.missing(T, True) == ["the command of t = 0.004 s (pom -> nmpc)"]
    without = RealtimeStart(2, T, 5.0, 30.0, need_command=False)  # the hover input: no rotorcraft, no nmpc
    without.begin(0.0)
    without.step(0.004)
    assert without.missing(T, True) == []


def test_a_warmup_that_never_completes_is_an_error_naming_what_is_missing():
    st = RealtimeStart(5, T, timeout_s=2.0, first_timeout_s=30.0, need_command=True)
    st.begin(100.0)
    assert st.overdue(0, False, 120.0) is None  # the first period may take 30 s
    text = st.overdue(0, False, 131.0)
    assert "warm-up period 1 of 5" in text and "rotor speeds" in text and "rotorcraft" in text
    assert st.overdue(0, True, 131.0) is None  # nothing missing: not overdue
    st.step(131.0)
    st.note_command(0)
    assert st.overdue(T, True, 132.5) is None
    text = st.overdue(T, True, 133.5)
    assert "period 2 of 5" in text and "bound 2 s" in text and "command of t = 0.004 s" in text


def test_no_warmup_is_done_at_once_and_bad_arguments_are_refused():
    st = RealtimeStart(0, T, 5.0, 30.0, need_command=True)
    st.begin(3.0)
    assert st.done and st.summary() == {"warmup_periods": 0, "warmup_wall_s": 0.0}
    with pytest.raises(ValueError):
        RealtimeStart(-1, T, 5.0, 30.0, True)
    with pytest.raises(ValueError):
        RealtimeStart(1, T, 0.0, 30.0, True)


def test_deadline_log_counts_round_trips_lateness_and_misses():
    log = DeadlineLog(T, 0.004)
    log.stepped(4 * MS, due_wall=1.000, wall=1.0005)   # period [0, 4) ms out; its speeds back 1 ms later
    log.speed_arrived(8 * MS, 1.0015)
    log.stepped(8 * MS, due_wall=1.004, wall=1.010)    # a late tick
    log.speed_arrived(11 * MS, 1.011)                  # not the period's last speed: no round trip
    log.speed_arrived(12 * MS, 1.020)                  # 10 ms: longer than a period
    log.speed_arrived(12 * MS, 1.021)                  # a duplicate: counted once
    log.missed(8 * MS)
    s = log.summary()
    assert s["round_trip_ms"]["n"] == 2 and s["round_trip_ms"]["max"] == pytest.approx(10.0)
    assert s["round_trip_ms"]["p50"] == pytest.approx(1.0)
    assert s["tick_lateness_ms"]["max"] == pytest.approx(6.0) and s["tick_lateness_ms"]["n"] == 2
    assert s["round_trips_over_period"] == 1 and s["deadline_misses"] == 1 and s["miss_times_s"] == [0.008]
    assert distribution_ms([]) == {"p50": None, "p99": None, "max": None, "n": 0}
    with pytest.raises(ValueError):
        DeadlineLog(0, 0.004)


def _flat(**kw):
    return {"realtime.priority": kw.get("priority", 50), "realtime.cpu_affinity": kw.get("cpus", []),
            "realtime.lock_memory": kw.get("lock", False), "realtime.freeze_gc": kw.get("freeze", False)}


def test_rt_settings_are_validated_by_the_schema_and_against_this_machine():
    schema = load_schema().select(("realtime",))
    for bad, key in ((_flat(priority=99), "realtime.priority"), (_flat(priority=-1), "realtime.priority"),
                     (_flat(cpus=[0, 0]), "realtime.cpu_affinity"), (_flat(cpus=[-1]), "realtime.cpu_affinity")):
        with pytest.raises(ConfigError, match=key):
            schema.validate(bad, "test")
    assert schema.validate(_flat(), "test")["realtime.priority"] == 50
    mine = sorted(os.sched_getaffinity(0))
    got = rt_setup.rt_settings_from(_flat(cpus=mine[:1]), "test")
    assert got.cpu_affinity == tuple(mine[:1]) and got.priority == 50 and got.any
    with pytest.raises(ConfigError, match="this machine"):
        rt_setup.rt_settings_from(_flat(cpus=[max(mine) + 1]), "test")
    assert not rt_setup.rt_settings_from(_flat(priority=0), "test").any


def test_fifo_not_permitted_warns_and_leaves_the_default_scheduler(monkeypatch):
    def refuse(tid, policy, param):
        if policy == os.SCHED_FIFO:
            raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    warnings = []
    got = rt_setup.apply(rt_setup.RtSettings(priority=50, cpu_affinity=(), lock_memory=False), warnings.append)
    assert got == {"scheduler": "other", "priority": 0, "cpu_affinity": None, "memory_locked": False, "gc_frozen": 0}
    assert len(warnings) == 1 and "rtprio" in warnings[0] and "not permitted" in warnings[0]


def test_the_realtime_report_keeps_its_keys_and_adds_the_accounting():
    from aphi.tools.bench_graph import realtime_report, table

    log = DeadlineLog(T, 0.004)
    log.stepped(4 * MS, 1.0, 1.0001)
    log.speed_arrived(8 * MS, 1.0021)
    start = RealtimeStart(1, T, 5.0, 30.0, need_command=False)
    start.begin(0.5)
    start.step(0.6)
    stats = {"simulator": {"counters": {"periods": 2, "deadline_misses": 0, "held_steps": 0, "catch_up_periods": 0},
                           "realtime": {**log.summary(), **start.summary(), "scheduler": {"scheduler": "fifo",
                                                                                           "priority": 50}}},
             "nmpc": {"counters": {"safe_mode_entries": 0, "held_commands": 0}},
             "rotorcraft": {"counters": {"held_commands": 0, "late_commands": 3}}}
    rep = realtime_report(stats)
    assert {"periods", "deadline_misses", "deadline_miss_fraction", "holds", "catch_ups", "retract"} <= set(rep)
    assert rep["round_trip_ms"]["max"] == pytest.approx(2.0) and rep["late_commands"] == 3
    assert rep["warmup_periods"] == 1 and rep["scheduler"]["scheduler"] == "fifo"
    doc = {"scenario": "s", "sim_time_s": 0.008, "mode": "realtime", "record": False, "compose": False,
           "cpu_s_per_sim_s": {"total": 0.0}, "deliveries_per_period": {"total": 0.0}, "nodes_total": 0.0,
           "launcher_cpu_s_per_sim_s": 0.0, **rep}
    text = table(doc)
    assert "round trip simulator -> rotorcraft -> simulator: p50 2.00" in text and "fifo 50" in text
    assert "3 commands came after" in text


def test_realtime_rotorcraft_takes_the_newest_command_once():
    """Real time: period t_k runs on its /clock with the command of t_{k-1}, which arrived after
    the clock of its own period (it used to be dropped, and no command was ever applied); a
    command is taken by one period only, so a dead nmpc still trips the input watchdog."""
    import rclpy

    from aphi_control.nodes.rotorcraft_node import RotorcraftNode
    from aphi_ros import conversions as cv

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = RotorcraftNode(context=ctx, cli_args=["--ros-args", "-p", "sim.mode:=realtime",
                                                 "-p", "sim.wait_for_graph:=false"])
    try:
        command = cv.RotorSpeedsCdr(node.names).cdr
        node._on_clock(cv.clock_to_cdr(0))
        node._on_command(command(0, node.core.esc.speed_hz + 1.0))  # the command of t = 0, after its clock
        assert node.core.counters["commands"] == 0
        node._on_clock(cv.clock_to_cdr(T))
        assert node.core.counters["commands"] == 1
        node._on_clock(cv.clock_to_cdr(2 * T))  # no newer command: none taken (held by the ESC)
        assert node.core.counters["commands"] == 1
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_freezing_the_garbage_collector_moves_the_start_up_objects_out_of_its_passes():
    import gc

    try:
        got = rt_setup.apply(rt_setup.RtSettings(priority=0, cpu_affinity=(), lock_memory=False, freeze_gc=True),
                             pytest.fail)
        assert got["gc_frozen"] > 0 and gc.get_freeze_count() > 0 and got["scheduler"] == "other"
    finally:
        gc.unfreeze()


def test_the_simulator_stops_with_an_error_when_the_warmup_does_not_complete():
    """The real-time start in the simulator node: a warm-up period is stepped once its speeds are
    there; one that waits is re-sent after sim.resend_after, and past its bound it ends the node
    with exit code 1 and an error (no hang)."""
    import time

    import rclpy

    from aphi_ros import conversions as cv
    from aphi_sim.nodes.simulator_node import SimulatorNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = SimulatorNode(context=ctx, cli_args=["--ros-args", "-p", "sim.mode:=realtime",
                                                "-p", "sim.wait_for_graph:=false", "-p", "sim.start_delay:=0.0",
                                                "-p", "sim.realtime_warmup:=3", "-p", "sim.lockstep_timeout:=0.05",
                                                "-p", "sim.resend_after:=0.01"])
    try:
        node._on_wall_timer()
        node._on_wall_timer()  # t = 0 out
        speeds = cv.RotorSpeedsCdr(cv.rotor_names(node.n_rotors)).cdr
        for j in range(1, node.n_sub + 1):  # the rotorcraft's answer to t = 0 (the nmpc has not commanded yet)
            node._on_speed(speeds(j * node.dt_ns, node.hover_speed))
        node._on_realtime_tick()
        assert node.rt_start.stepped == 1 and node.t_ns == node.period_ns and not node.finished
        node._on_realtime_tick()  # nothing for the next period: waiting, within the bound
        assert node.rt_start.stepped == 1 and not node.finished and node.counters["resends"] == 0
        time.sleep(0.02)
        node._on_realtime_tick()  # waited past sim.resend_after: the period is re-sent (the heal)
        assert node.counters["resends"] == 1 and not node.finished
        time.sleep(0.04)
        node._on_realtime_tick()
        assert node.finished and node.exit_code == 1 and node.counters["deadline_misses"] == 0
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
