"""The live view: a WebSocket client connects to the session's Foxglove server, subscribes to the
load cell's channel and decodes its messages (CDR, with the advertised ros2msg schema) while a bag
plays through the scene runner."""

from __future__ import annotations

import json
import math
import socket
import struct
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from _ws_client import WebSocketClient
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "install/fingertip_sensors/lib/fingertip_sensors/fingertip-run"
LOAD_CELL = "/fingertip/load_cell/wrench"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _connect(port: int, runner: subprocess.Popen[str], timeout: float) -> WebSocketClient:
    deadline = time.monotonic() + timeout
    while True:
        try:
            return WebSocketClient("127.0.0.1", port)
        except OSError:
            if runner.poll() is not None or time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def test_a_websocket_client_receives_decoded_messages_while_a_bag_plays(tmp_path: Path) -> None:
    port = _free_port()
    run_file = tmp_path / "live.yaml"
    run_file.write_text(
        yaml.safe_dump(
            {
                "session": "live",
                "fingertip": "paper",
                # The paper bag (3 s) at a quarter speed plays 12 s: a client that connects and
                # subscribes seconds late on a loaded machine still gets its 200 messages (at 1x the
                # whole bag was over before such a client subscribed, and it got none).
                "source": {"kind": "bag", "bag": str(ROOT / "bags/paper"), "rate": 0.25},
                "outputs": {"detector": True, "live_view": {"host": "127.0.0.1", "port": port}},
            }
        )
    )
    started = time.monotonic()
    runner = subprocess.Popen(
        [str(RUN), str(run_file), "--out", str(tmp_path / "out")],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        client = _connect(port, runner, 90.0)
        info = client.next_json("serverInfo")
        assert info["name"] == "fingertip slip suite"
        channels: dict[str, dict[str, object]] = {}
        while LOAD_CELL not in channels:
            for ch in client.next_json("advertise", 60.0)["channels"]:
                channels[str(ch["topic"])] = ch
        channel = channels[LOAD_CELL]
        assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg"
        assert channel["schemaName"] == "geometry_msgs/msg/WrenchStamped"
        refusal = f"Unknown channel ID: {channel['id']}"
        subscribe = json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channel["id"]}]})
        client.send_text(subscribe)
        subscribed_after = time.monotonic() - started
        refused = 0
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(str(channel["schema"]), "geometry_msgs/msg/WrenchStamped"))
        decoded = []
        deadline = time.monotonic() + 60.0
        closed = ""
        while len(decoded) < 200 and time.monotonic() < deadline:
            try:
                opcode, payload = client.receive()
            except ConnectionError as err:  # the session ended: judged below, with its output
                closed = str(err)
                break
            if opcode == 0x1 and json.loads(payload).get("message") == refusal:
                # foxglove-sdk 0.30 advertises a new channel to its clients a moment before it
                # accepts subscriptions to it (its log: "attempted to subscribe to unknown
                # channel"); a client told so asks again, as the Foxglove app's user would.
                refused += 1
                time.sleep(0.1)
                client.send_text(subscribe)
                continue
            if opcode != 0x2 or payload[0] != 0x01:
                continue
            subscription, _log_time = struct.unpack_from("<IQ", payload, 1)
            assert subscription == 7
            decoded.append(store.deserialize_cdr(payload[13:], "geometry_msgs/msg/WrenchStamped"))
        client.close()
        out, _ = runner.communicate(timeout=120)
    finally:
        if runner.poll() is None:
            runner.terminate()
            runner.wait(30)
    log = tmp_path / "out/live/logs/live_view.log"
    log_text = log.read_text() if log.exists() else "(no log)"
    assert len(decoded) >= 200, (
        f"{len(decoded)} messages decoded ({closed or 'open'}; subscribed {subscribed_after:.1f} s after the "
        f"runner started, refused {refused} times); runner:\n{out}\nlive_view:\n{log_text}"
    )
    for msg in decoded:
        # The bag's own values: its clock (t = 0 at 1700000000 s), friction negative, y unmeasured.
        assert 1_700_000_000 <= msg.header.stamp.sec <= 1_700_000_008
        assert msg.wrench.force.x <= 0.01 and math.isnan(msg.wrench.force.y) and msg.wrench.force.z > 0.5
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in decoded]
    assert stamps == sorted(stamps)
    assert runner.returncode == 0, out
    assert "starts: slip_detector, live_view, bag_replay" in out, out
