"""``aphi launch --foxglove PORT``: a WebSocket client (the Foxglove protocol) connects, sees the
contract's channels, /tf, /tf_static and the markers advertised with their ros2msg schemas, and
receives a message of every streaming channel within 2 s once the graph runs, and the server
answers none of its requests with an error (such as "Unknown channel ID": a channel advertised
before the server could take a subscription to it)."""
from __future__ import annotations

import asyncio
import json
import signal
import socket
import struct
import subprocess
import sys
import time

from aphi.tools import ros_env
from aphi_msgs_doc.contract import CONTRACT, TOPICS

WAIT_S = 300.0  # bound on start-up on a loaded machine (not a timing assert)
WITHIN_S = 2.0  # the target: every streaming channel delivers within 2 s of the graph running
# (2 s of wall time, or of simulated time when the graph runs slower than real time: on a loaded
# 2-core machine it ran at 0.18x, and the nmpc's first step record came after 2 s of wall time)
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
_CLAIMS: list = []
STATUS_ERROR = 2  # the level of a status message that reports an error
CONDITIONAL = {TOPICS.disturbance_estimate, TOPICS.truth_disturbance}
"""Published only with nmpc.disturbance_observer on / a scenario with disturbances (hybrid_push_low has
neither): advertised (every contract channel exists before the server listens) but silent here."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _streaming() -> set[str]:
    """The topics with a rate (not 'event': latched state, live goals), and /tf_static, which
    the live view repeats (a client connecting later gets the static frames too)."""
    specs = CONTRACT.expected({"nmpc.controller": "hybrid"})
    out = {n for n, s in specs.items() if s.rate != "event" and s.publishers and n not in CONDITIONAL}
    return out | {n for n, v in CONTRACT.visualization.items() if v["rate"] != "event"} | {TOPICS.tf_static}


async def _client(port: int, proc: subprocess.Popen) -> tuple[dict, dict[str, float], list[str]]:
    import websockets

    end = time.monotonic() + WAIT_S
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS,
                                          max_size=None, open_timeout=5)
            break
        except OSError:
            assert proc.poll() is None and time.monotonic() < end, "the live view never listened"
            await asyncio.sleep(0.5)
    channels: dict[int, dict] = {}
    first: dict[str, float] = {}
    errors: list[str] = []
    t_running = None
    async with ws:
        wanted = _streaming() | {TOPICS.tf_static}
        while not wanted <= {c["topic"] for c in channels.values()}:
            assert time.monotonic() < end, sorted(wanted - {c["topic"] for c in channels.values()})
            msg = json.loads(await asyncio.wait_for(ws.recv(), WAIT_S))
            if msg.get("op") == "advertise":
                channels.update({c["id"]: c for c in msg["channels"]})
        subs = {k: c["id"] for k, c in enumerate(channels.values(), start=1)}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": k, "channelId": cid} for k, cid in subs.items()]}))
        topic_of = {k: channels[cid]["topic"] for k, cid in subs.items()}
        sim_s = 0.0  # the graph's simulated time, from the /clock frames

        def waiting() -> bool:
            return t_running is None or sim_s < WITHIN_S or time.monotonic() < t_running + WITHIN_S + 1.0

        while waiting() and not _streaming() <= set(first):
            try:
                frame = await asyncio.wait_for(ws.recv(), WAIT_S)
            except asyncio.TimeoutError:
                break
            if isinstance(frame, str):
                status = json.loads(frame)
                if status.get("op") == "status" and status.get("level") == STATUS_ERROR:
                    errors.append(status.get("message"))
            elif frame[0] == 1:  # MessageData: op, sub id, log time, CDR
                (sub_id,) = struct.unpack_from("<I", frame, 1)
                now = time.monotonic()
                if topic_of[sub_id] == TOPICS.clock:  # the graph runs from its first period on
                    t_running = t_running or now
                    sec, nsec = struct.unpack_from("<iI", frame, 1 + 4 + 8 + 4)
                    sim_s = sec + nsec * 1e-9
                    assert 0.0 <= sim_s <= 60.0 and nsec < 1_000_000_000, (sec, nsec)  # a Clock, parsed right
                if t_running is not None:
                    first.setdefault(topic_of[sub_id], (now - t_running, sim_s))
    return channels, first, errors


def test_foxglove_live_view_advertises_and_streams_every_channel(tmp_path):
    claim = ros_env.claim_domain_id()
    _CLAIMS.append(claim)
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "aphi.cli", "launch", "hybrid_push_low", "--duration", "20",
                             "--no-record", "--foxglove", str(port), "--domain-id", str(claim.domain_id),
                             "--out", str(tmp_path / "run")], env=ros_env.ros_env(claim.domain_id),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        channels, first, errors = asyncio.run(_client(port, proc))
    finally:
        proc.send_signal(signal.SIGINT)
        err = proc.communicate(timeout=WAIT_S)[1]
    by_topic = {c["topic"]: c for c in channels.values()}
    for topic, c in by_topic.items():
        assert c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg", topic
        assert c["schemaName"].count("/msg/") == 1 and c["schema"].strip(), topic
    assert by_topic[TOPICS.tf]["schemaName"] == "tf2_msgs/msg/TFMessage"
    assert by_topic[TOPICS.markers]["schemaName"] == "visualization_msgs/msg/MarkerArray"
    late = {t: (round(w, 2), round(sim, 3)) for t, (w, sim) in first.items() if w > WITHIN_S and sim > WITHIN_S}
    missing = sorted(_streaming() - set(first))
    assert not missing and not late and not errors, (missing, late, errors, err[-2000:])


def test_default_ports_agree():
    from aphi.tools.launcher import DEFAULT_FOXGLOVE_PORT
    from aphi.tools.live_view import DEFAULT_PORT

    assert DEFAULT_FOXGLOVE_PORT == DEFAULT_PORT
