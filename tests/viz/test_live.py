"""run --live: a Foxglove WebSocket server on the loopback interface, fed by the simulation."""

from __future__ import annotations

import asyncio
import json
import math
import threading

import pytest

pytest.importorskip("foxglove", reason="needs the foxglove extra (Foxglove SDK)")
websockets = pytest.importorskip("websockets", reason="needs the websockets client")

from cdprfollow.errors import ScenarioError  # noqa: E402
from cdprfollow.study.build import build_experiment  # noqa: E402
from cdprfollow.study.experiment import bind_live, run_experiment  # noqa: E402
from cdprfollow.viz.foxglove_log import TOPICS  # noqa: E402
from cdprfollow.viz.live import LiveView  # noqa: E402
from cdprfollow.study.scenario import load_scenario  # noqa: E402
from cdprfollow.sim.world import simulate  # noqa: E402

SHORT = ["simulation.duration=1.5", "trajectory.start_time=1"]


def test_only_loopback() -> None:
    for host in ("0.0.0.0", "192.168.1.10", "example.org"):
        with pytest.raises(ScenarioError, match="loopback"):
            LiveView(host=host)
    with pytest.raises(ScenarioError, match="--live-speed"):
        LiveView(speed=0.0)


def test_a_client_receives_the_advertised_channels_and_data() -> None:
    exp = build_experiment(load_scenario("acrobot", SHORT))
    live = LiveView(port=0, speed=math.inf)
    url = live.start()
    assert url.startswith("ws://127.0.0.1:") and live.port > 0
    on_tick = bind_live(live, exp)  # creates (advertises) the channels

    async def client() -> tuple[dict, set[str], int]:
        async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"],
                                      open_timeout=10) as ws:
            info, channels = None, {}
            while set(channels.values()) != set(TOPICS):
                msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
                if msg["op"] == "serverInfo":
                    info = msg
                elif msg["op"] == "advertise":
                    channels.update({c["id"]: c["topic"] for c in msg["channels"]})
            tf = next(i for i, t in channels.items() if t == "/tf")
            await ws.send(json.dumps({"op": "subscribe",
                                      "subscriptions": [{"id": 7, "channelId": tf}]}))
            await asyncio.sleep(0.2)
            run = threading.Thread(target=simulate, args=(exp.world, exp.controller, 1.5,
                                                          exp.rates),
                                   kwargs={"on_tick": on_tick})
            run.start()
            data = 0
            try:
                while data < 3:
                    frame = await asyncio.wait_for(ws.recv(), 10)
                    if isinstance(frame, bytes) and frame[0] == 0x01:  # message data
                        assert int.from_bytes(frame[1:5], "little") == 7
                        data += 1
            finally:
                run.join()
            live.close()  # the server stops: the client is disconnected
            with pytest.raises(websockets.ConnectionClosed):
                for _ in range(1000):
                    await asyncio.wait_for(ws.recv(), 10)
            return info, set(channels.values()), data

    try:
        info, topics, data = asyncio.run(client())
    finally:
        live.close()
    assert info is not None and info["name"] == "cdpr-follow"
    assert topics == set(TOPICS) and data >= 3
    assert live.ticks == 16


def test_run_experiment_with_live_leaves_pacing_out_of_the_wall_time() -> None:
    """The pacing's sleep is subtracted from the reported wall time: an accounting identity
    (wall + idle + log writing ≤ the elapsed time of the call), whatever the machine's speed.
    At 1× real time, 1.5 s simulated leaves the pacing almost all of the 1.5 s to sleep."""
    import time

    with LiveView(port=0, speed=1.0) as live:
        start = time.perf_counter()
        result = run_experiment(load_scenario("acrobot", SHORT), live=live)
        elapsed = time.perf_counter() - start
    assert live.ticks == len(result.log) == 16
    assert live.idle_s > 0.0
    m = result.metrics
    assert m["wall_time_s"] + live.idle_s + m["log_write_time_s"] <= elapsed
    assert m["wall_time_s"] > 0.0


def test_a_busy_port_is_a_one_line_error() -> None:
    with LiveView(port=0) as first:
        with pytest.raises(ScenarioError, match="cannot start the Foxglove server"):
            LiveView(port=first.port).start()
