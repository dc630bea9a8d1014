"""Bounded channel reads (issue 15): a size cap, streamed JSON that leaves the event loop
free, and channel names with any character (including "/") addressable."""

from __future__ import annotations

import json
import socket
import threading
import time
import urllib.parse
import urllib.request

import numpy as np
import pytest

from tests.backend.factories import upload_event
from vmast.io.channel import Channel


def _dac(name: str, data: np.ndarray, fs: float = 512.0) -> tuple[str, bytes]:
    from vmast.io.dac import dac_bytes

    return name, dac_bytes(Channel(name=name, units="g", dt=1.0 / fs, data=data))


def test_full_resolution_read_is_capped(make_client):
    client = make_client(max_channel_samples=5000)
    y = np.sin(np.arange(20_000) / 50.0)
    ev = upload_event(client, [_dac("long_1.dac", y)]).json()
    r = client.get(f"/api/events/{ev['id']}/channels/1")
    assert r.status_code == 422
    d = r.json()["detail"]
    assert "max_points" in d and "20000 samples" in d and "VMAST_MAX_CHANNEL_SAMPLES" in d
    # an envelope, or a window under the cap, is fine
    r = client.get(f"/api/events/{ev['id']}/channels/1?max_points=1000")
    assert r.status_code == 200 and r.json()["envelope"] is True and len(r.json()["y"]) <= 1000
    r = client.get(f"/api/events/{ev['id']}/channels/1?t_start=1&t_end=5")
    assert r.status_code == 200 and r.json()["envelope"] is False
    assert r.json()["n"] == 5 * 512 - 512 + 1 + 1 or abs(r.json()["n"] - 2049) <= 2


def test_streamed_json_is_exact(client):
    rng = np.random.default_rng(3)
    y = rng.normal(size=200_003).astype(np.float32).astype(np.float64)  # > 3 blocks
    ev = upload_event(client, [_dac("exact_1.dac", y)]).json()
    r = client.get(f"/api/events/{ev['id']}/channels/1")
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    d = json.loads(r.content)
    assert d["samples"] == len(y) and d["n"] == len(y) and d["envelope"] is False
    np.testing.assert_array_equal(np.asarray(d["y"]), y)
    np.testing.assert_allclose(np.asarray(d["t"]), np.arange(len(y)) / 512.0, rtol=0,
                               atol=1e-9)
    assert d["stats"]["max"] == pytest.approx(y.max())


@pytest.mark.parametrize("name", ["F_A/z", "a/b/c", "load 50% #2", "x?y=1&z", "..", "%2F"])
def test_any_channel_name_is_addressable(client, name):
    from vmast.io.channel import ChannelSet
    from vmast.io.rpc3 import rpc3_bytes

    t = np.arange(512) / 512.0
    cs = ChannelSet([Channel(name=name, units="N", dt=1 / 512, data=np.sin(t)),
                     Channel(name="plain", units="N", dt=1 / 512, data=np.cos(t))], name="e")
    r = upload_event(client, [("names.rsp", rpc3_bytes(cs))])
    assert r.status_code == 201, r.text
    ev = r.json()
    assert [c["name"] for c in ev["channels"]] == [name, "plain"]
    # the query form: any name, also those a URL path rewrites ("..")
    r = client.get(f"/api/events/{ev['id']}/channel", params={"channel": name})
    assert r.status_code == 200, r.text
    assert r.json()["name"] == name
    np.testing.assert_allclose(r.json()["y"], np.sin(t), atol=1e-6)
    # the path form (encodeURIComponent), as the dashboard sends it ("%2F" itself: the
    # test client decodes a path twice, so only the query form is checked for it)
    if name not in ("..", "%2F"):
        r = client.get(f"/api/events/{ev['id']}/channels/{urllib.parse.quote(name, safe='')}")
        assert r.status_code == 200, r.text
        assert r.json()["name"] == name


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_long_read_does_not_stall_health(make_settings):
    """While a 1.9 M-sample channel is read (≈ 80 MB of JSON), /api/health keeps answering."""
    import uvicorn

    from backend.app import create_app
    from tests.backend.factories import upload_event as _up

    settings = make_settings()
    app = create_app(settings)
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    th = threading.Thread(target=server.run, daemon=True)
    th.start()
    base = f"http://127.0.0.1:{port}"
    for _ in range(100):
        if server.started:
            break
        time.sleep(0.05)
    try:
        from fastapi.testclient import TestClient

        up = TestClient(app, base_url="http://127.0.0.1")
        n = 1_900_000
        ev = _up(up, [_dac("big_1.dac", np.sin(np.arange(n) / 1000.0))]).json()
        done = threading.Event()
        took: list[float] = []

        def big() -> None:
            t = time.perf_counter()
            with urllib.request.urlopen(f"{base}/api/events/{ev['id']}/channels/1",
                                        timeout=120) as r:
                body = r.read()
            took.append(time.perf_counter() - t)
            assert len(json.loads(body)["y"]) == n
            done.set()

        bt = threading.Thread(target=big)
        bt.start()
        lat: list[float] = []
        while not done.is_set():
            t = time.perf_counter()
            with urllib.request.urlopen(f"{base}/api/health", timeout=60) as r:
                assert r.status == 200
            lat.append(time.perf_counter() - t)
            time.sleep(0.02)
        bt.join()
        assert took, "the long read failed"
        # health answered during the read, and never waited for most of it
        assert len(lat) >= 3, (lat, took)
        assert max(lat) < 0.5 * took[0], (max(lat), took[0])
    finally:
        server.should_exit = True
        th.join(10)
