"""The nodes' parameters as a ROS user sees them: asked through each running node's parameter
services (describe / list / set), as ``ros2 param`` does.  Every parameter has a description with
its unit and a range or constraints in its descriptor, read_only as the schema says; a read-only
parameter set at run time is refused with a reason; a bad live value is refused before it is
applied; use_sim_time contrary to the node's clock is an error at start."""
from __future__ import annotations

import importlib

import pytest

import rclpy  # noqa: E402  (a missing rclpy fails the run, never skips it)

from rcl_interfaces.srv import DescribeParameters, ListParameters, SetParameters, SetParametersAtomically  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from aphi_base.schema import load_schema  # noqa: E402
from aphi_ros.node import ROS_TYPES  # noqa: E402
from conftest import NODE_MODULES  # noqa: E402
from test_graph_nodes import _args, _node_classes, _write_params, graph_factory  # noqa: E402,F401

ROS_OWN = {"use_sim_time", "start_type_description_service"}
"""Parameters every rclpy node declares itself (their descriptors are rclpy's)."""
QUIET = {"sim": {"duration": 0.02, "seed": 1}}


def _call(g, node_name: str, srv_type, service: str, request, timeout: float = 30.0):
    client = g.obs.create_client(srv_type, f"/{node_name}/{service}")
    assert g.spin_until(client.service_is_ready, timeout), f"/{node_name}/{service} not available"
    future = client.call_async(request)
    assert g.spin_until(future.done, timeout), f"/{node_name}/{service} did not answer"
    g.obs.destroy_client(client)
    return future.result()


def _set(g, node_name: str, *params: Parameter, atomically: bool = False):
    if atomically:
        req = SetParametersAtomically.Request(parameters=[p.to_parameter_msg() for p in params])
        return _call(g, node_name, SetParametersAtomically, "set_parameters_atomically", req).result
    req = SetParameters.Request(parameters=[p.to_parameter_msg() for p in params])
    return _call(g, node_name, SetParameters, "set_parameters", req).results[0]


def test_every_parameter_is_described_through_the_parameter_services(tmp_path, graph_factory):  # noqa: F811
    g = graph_factory(list(_node_classes()), _write_params(tmp_path, QUIET))
    schema = load_schema()
    shown = False
    for name, node in g.nodes.items():
        listed = _call(g, name, ListParameters, "list_parameters", ListParameters.Request()).result.names
        own = sorted(set(listed) - ROS_OWN)
        declared = sorted(node._flat)  # the schema's, named maps instantiated for the names given
        assert declared == sorted(e.name for e in schema.select(type(node).declared_sections()).instantiate(declared)
                                  if e.name in node._flat or not e.optional), name
        assert own == declared, name
        descs = _call(g, name, DescribeParameters, "describe_parameters",
                      DescribeParameters.Request(names=own)).descriptors
        assert [d.name for d in descs] == own
        for d in descs:
            e = node.schema[d.name]
            where = f"{name}: {d.name}"
            assert d.description.strip() and d.description.endswith(f" [{e.unit}]"), where
            assert d.additional_constraints.strip() or d.floating_point_range or d.integer_range, where
            assert d.read_only == e.read_only, where
            assert d.type == ROS_TYPES[e.type].value and not d.dynamic_typing, where
            r = e.range()
            if r is not None:
                got = d.floating_point_range or d.integer_range
                assert len(got) == 1 and (got[0].from_value, got[0].to_value) == r, where
            else:
                assert not d.floating_point_range and not d.integer_range, where
            if not shown and d.name == "nmpc.T_s":
                print(f"\ndescribe_parameters /{name} nmpc.T_s:\n{d}")
                shown = True
    live = {d for n, node in g.nodes.items() for d in node._flat if not node.schema[d].read_only}
    assert live == {e.name for e in schema if not e.read_only}
    assert {n.split(".")[0] for n in live} == {"maneuver", "rotorcraft"}


def test_read_only_refused_and_live_values_validated_before_they_apply(tmp_path, graph_factory):  # noqa: F811
    names = ["rotorcraft", "maneuver", "nmpc"]
    g = graph_factory(names, _write_params(tmp_path, {"sim": {**QUIET["sim"], "graph_nodes": names}}))
    rc, m, nmpc = g.nodes["rotorcraft"], g.nodes["maneuver"], g.nodes["nmpc"]

    # read-only: refused with a reason naming the parameter, nothing changes
    r = _set(g, "nmpc", Parameter("nmpc.N", value=5))
    assert not r.successful and "nmpc.N" in r.reason and "read-only" in r.reason, r.reason
    assert nmpc.get_parameter("nmpc.N").value == 10 and nmpc.config["nmpc"].N == 10
    r = _set(g, "rotorcraft", Parameter("rotorcraft.command_timeout", value=9.0))
    assert not r.successful and "rotorcraft.command_timeout" in r.reason and "read-only" in r.reason

    # a bad live value: refused before it is applied (parameter and node state unchanged)
    before = rc.config
    for bad in (-1.0, 0.0, float("nan")):
        r = _set(g, "rotorcraft", Parameter("rotorcraft.watchdog_timeout", value=bad))
        assert not r.successful and "rotorcraft.watchdog_timeout" in r.reason, r.reason
    assert rc.get_parameter("rotorcraft.watchdog_timeout").value == 0.5
    assert rc.config is before and rc.core.params.watchdog_timeout_s == 0.5
    r = _set(g, "rotorcraft", Parameter("rotorcraft.watchdog_timeout", value="soon"))
    assert not r.successful, "a string for a double"
    # a good one is applied (post-set), an integer given for a double too
    r = _set(g, "rotorcraft", Parameter("rotorcraft.watchdog_timeout", value=0.3))
    assert r.successful, r.reason
    assert rc.core.params.watchdog_timeout_s == 0.3 and rc.get_parameter("rotorcraft.watchdog_timeout").value == 0.3
    assert _set(g, "rotorcraft", Parameter("rotorcraft.ramp_down_duration", value=2)).successful
    assert rc.core.params.ramp_down_s == 2.0

    # the maneuver: times not increasing, refused with the reason; the trajectory unchanged
    traj = m.config["trajectory"]
    r = _set(g, "maneuver", Parameter("maneuver.times", value=[0.0, 2.0, 1.0]),
             Parameter("maneuver.yaws", value=[0.0, 0.0, 0.0]),
             Parameter("maneuver.positions", value=[0.0, 0.0, 1.5] * 3), atomically=True)
    assert not r.successful and "maneuver.times" in r.reason and "strictly increasing" in r.reason, r.reason
    assert m.config["trajectory"] is traj and list(m.get_parameter("maneuver.times").value) == [0.0]
    # lengths that do not match the times: refused naming the key
    r = _set(g, "maneuver", Parameter("maneuver.times", value=[0.0, 2.0]))
    assert not r.successful and "maneuver.positions" in r.reason, r.reason
    # a consistent new maneuver is applied
    r = _set(g, "maneuver", Parameter("maneuver.times", value=[0.0, 2.0]),
             Parameter("maneuver.yaws", value=[0.0, 0.1]),
             Parameter("maneuver.positions", value=[0.0, 0.0, 1.5, 0.0, 0.5, 1.5]), atomically=True)
    assert r.successful, r.reason
    assert m.config["trajectory"] is not traj and m.config["trajectory"].end_time == 2.0

    # use_sim_time cannot be switched off on a node that runs on /clock
    r = _set(g, "maneuver", Parameter("use_sim_time", value=False))
    assert not r.successful and "use_sim_time must be true" in r.reason, r.reason


@pytest.mark.parametrize("name, value, reason", [
    ("pom", "false", "pom runs on the simulator's /clock: use_sim_time must be true"),
    ("nmpc", "false", "nmpc runs on the simulator's /clock: use_sim_time must be true"),
    ("simulator", "true", "the simulator is the clock, it publishes /clock: use_sim_time must be false"),
])
def test_use_sim_time_against_the_clock_is_an_error(name, value, reason, capsys):
    main = importlib.import_module(NODE_MODULES[name]).main
    with pytest.raises(SystemExit) as exc:
        main(_args() + ["-p", f"use_sim_time:={value}"])
    assert exc.value.code == 1
    err = capsys.readouterr().err
    assert f"[{name}] error: invalid parameters:" in err and "'use_sim_time'" in err and reason in err, err


def test_a_bad_override_names_the_parameter_at_start(capsys):
    main = importlib.import_module(NODE_MODULES["rotorcraft"]).main
    with pytest.raises(SystemExit) as exc:  # -p, a strict bound the ROS range cannot say
        main(_args() + ["-p", "rotorcraft.rate_min_fraction:=0.0"])
    assert exc.value.code == 1
    err = capsys.readouterr().err
    assert "'rotorcraft.rate_min_fraction' = 0.0: expected a number in (0, 1]" in err, err


def test_the_launchers_files_reach_the_nodes_in_order(tmp_path):
    """The launcher passes every config file, then the scenario's parameters, then -p: config/nodes.yaml
    is keyed /** so that the scenario's maneuver and a -p value override it (rcl ranks a node-name key
    above /** whatever the file order)."""
    import yaml

    from aphi.scenario import load_scenario
    from aphi.tools.launcher import config_files, scenario_parameters
    from aphi_control.nodes.maneuver_node import ManeuverNode

    sc = load_scenario("hybrid_push_low")
    path = tmp_path / "scenario_params.yaml"
    path.write_text(yaml.safe_dump(scenario_parameters(sc)))
    args = ["--ros-args"] + [a for f in config_files() + [path] for a in ("--params-file", str(f))]
    ctx = rclpy.Context()
    rclpy.init(args=args + ["-p", "maneuver.diagnostics_every:=7"], context=ctx)
    try:
        m = ManeuverNode(context=ctx)
        assert m.config["trajectory"].end_time == sc.waypoint_times_s[-1]
        assert m.config["diagnostics_every"] == 7
        m.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
