"""What the results page loads: a plot's channels in one request per result group, and
plotly.min.js at a URL naming its content with long cache headers."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import plotly

from backend.services.jobs import run_job
from tests.backend.factories import synthetic_dac_files, upload_event


def _full_job(client, settings, pf24, name: str) -> int:
    """A ``full`` job of a 4 s synthetic event (256 Hz) on PF 2.4, run here; its id."""
    ev = upload_event(client, synthetic_dac_files(name=name, duration_s=4.0, fs_hz=256.0)).json()
    batch = client.post("/api/jobs", json={"kind": "full", "event_ids": [ev["id"]],
                                           "vehicle_id": pf24["vehicle_id"],
                                           "powertrain_ids": [pf24["powertrain_id"]]}).json()
    jid = batch["jobs"][0]["id"]
    run_job(settings, jid, worker_id="test-worker")
    return jid


def test_a_plot_group_comes_in_one_request(client, settings, pf24):
    jid = _full_job(client, settings, pf24, "grp")
    names = ["F_A_z", "F_B_x", "defl_C_y"]
    g = client.get(f"/api/jobs/{jid}/channels/loads",
                   params={"names": ",".join(names), "max_points": 120})
    assert g.status_code == 200, g.text
    got = g.json()
    assert got["group"] == "loads" and [c["name"] for c in got["channels"]] == names
    for c in got["channels"]:      # the same answer as the one-channel request
        one = client.get(f"/api/jobs/{jid}/channels/loads/{c['name']}",
                         params={"max_points": 120}).json()
        assert c == one
        assert c["envelope"] and len(c["y"]) <= 120
        full = np.asarray(client.get(f"/api/jobs/{jid}/channels/loads/{c['name']}").json()["y"])
        assert max(c["y"]) == full.max() and min(c["y"]) == full.min()
    # a window, and the whole group when no names are given
    w = client.get(f"/api/jobs/{jid}/channels/drive",
                   params={"t_start": 1.0, "t_end": 2.0}).json()
    assert [c["name"] for c in w["channels"]] == [f"{m}_{a}" for m in "ABC" for a in "xyz"]
    assert all(not c["envelope"] and abs(c["t"][0] - 1.0) < 1 / 256 for c in w["channels"])
    bad = client.get(f"/api/jobs/{jid}/channels/loads", params={"names": "F_A_z,nope,F_Q_x"})
    assert bad.status_code == 404
    assert "'nope'" in bad.json()["detail"] and "'F_Q_x'" in bad.json()["detail"]
    assert client.get(f"/api/jobs/{jid}/channels/nope").status_code == 404
    assert client.get(f"/api/jobs/{jid}/channels/summary").status_code == 404


def test_a_plot_group_in_binary_is_the_json_answer(client, settings, pf24):
    """?format=binary (the results page's plot reads): the JSON answer's numbers bit for bit,
    as float64 arrays behind a JSON header (backend/api/channel_binary.py)."""
    import struct

    from backend.api.channel_binary import MEDIA_TYPE, decode_channels

    jid = _full_job(client, settings, pf24, "bin")
    for group, params in (("loads", {"names": "F_A_z,defl_C_y,F_B_x", "max_points": 120}),
                          ("accel_measured", {"max_points": 64}),           # derived, all
                          ("drive", {"t_start": 1.0, "t_end": 1.5}),        # every sample
                          ("motion", {"names": "acc_A_x", "max_points": 50,
                                      "t_start": 0.5, "t_end": 3.0})):
        js = client.get(f"/api/jobs/{jid}/channels/{group}", params=params)
        b = client.get(f"/api/jobs/{jid}/channels/{group}", params={**params, "format": "binary"})
        assert js.status_code == b.status_code == 200, b.text
        assert b.headers["content-type"] == MEDIA_TYPE
        body = b.content
        assert body[:4] == b"VMCB"
        (h,) = struct.unpack_from("<I", body, 4)
        assert (8 + h) % 8 == 0                           # the arrays are 8-byte aligned
        head = json.loads(body[8:8 + h])
        points = sum(c["points"] for c in head["channels"])
        assert len(body) == 8 + h + 16 * points           # t and y, float64 each
        assert decode_channels(body) == js.json()          # every number identical
        assert points > 0
    # refused as the JSON read is
    assert client.get(f"/api/jobs/{jid}/channels/loads",
                      params={"names": "nope", "format": "binary"}).status_code == 404
    assert client.get(f"/api/jobs/{jid}/channels/loads",
                      params={"format": "xml"}).status_code == 422


def test_a_plot_group_with_non_finite_samples_reads_them_as_null(client, settings, pf24,
                                                                 monkeypatch):
    """The group read answers NaN/±inf as null, as the one-channel read does (JSON has
    neither; it was a 500)."""
    import backend.services.stored as stored

    jid = _full_job(client, settings, pf24, "nan")
    real = stored.channel_envelope

    def with_gaps(*a, **kw):
        d = real(*a, **kw)
        d["y"] = list(d["y"])
        d["y"][1], d["y"][2] = float("nan"), float("-inf")
        return d
    monkeypatch.setattr(stored, "channel_envelope", with_gaps)
    g = client.get(f"/api/jobs/{jid}/channels/loads", params={"names": "F_A_z,F_B_x"})
    assert g.status_code == 200, g.text
    for c in g.json()["channels"]:
        assert c["y"][1] is None and c["y"][2] is None and c["y"][0] is not None
        one = client.get(f"/api/jobs/{jid}/channels/loads/{c['name']}").json()
        assert one["y"] == c["y"]


def test_binary_channels_flags_non_finite_samples():
    from backend.api.channel_binary import binary_channels, decode_channels

    r = binary_channels({"group": "g"}, [
        {"name": "a", "t": np.array([0.0, 1.0, 2.0]), "y": np.array([1.5, np.nan, -np.inf])},
        {"name": "b", "t": np.array([0.0]), "y": np.array([2.0])}])
    head = json.loads(r.body[8:8 + int.from_bytes(r.body[4:8], "little")])
    assert [c.get("nonfinite", False) for c in head["channels"]] == [True, False]
    assert decode_channels(r.body)["channels"][0]["y"] == [1.5, None, None]   # as JSON's null


def test_plotly_at_an_immutable_content_url(client):
    # the results page preloads it (and runs it once its API requests are out, plots.js)
    page = client.get("/jobs/1").text
    urls = re.findall(r'<link id="plotly-js" rel="preload" as="script" '
                      r'href="(/static/vendor/plotly-[0-9a-f]+\.min\.js)"[^>]*>', page)
    assert len(urls) == 1 and "/static/vendor/plotly.min.js" not in page
    for path in ("/", "/compare"):   # the other pages: a deferred script tag
        assert f'<script id="plotly-js" src="{urls[0]}" defer>' in client.get(path).text
    js = client.get(urls[0])
    assert js.status_code == 200
    assert js.headers["cache-control"] == "public, max-age=31536000, immutable"
    data = (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").read_bytes()
    assert js.content == data and hashlib.sha256(data).hexdigest().startswith(urls[0][22:38])
    # another content tag is not this file
    assert client.get("/static/vendor/plotly-0123456789abcdef.min.js").status_code == 404
    # sent gzip-compressed to a client that accepts it (the test client does, and unpacks it),
    # as it is to any other client
    assert js.headers["content-encoding"] == "gzip" and "accept-encoding" in js.headers["vary"].lower()
    assert int(js.headers["content-length"]) < len(data) / 2
    plain = client.get(urls[0], headers={"Accept-Encoding": "identity"})
    assert plain.content == data and "content-encoding" not in plain.headers
    # the plain URL keeps working (bookmarks, other tools)
    assert client.get("/static/vendor/plotly.min.js").content == data


def _imports(js: Path, seen: set[str]) -> set[str]:
    """The modules a page script imports, transitively (static ``import … from "./x.js"``)."""
    for name in re.findall(r'^import\s[^;]*?from\s+"\./([\w.]+\.js)"', js.read_text(),
                           flags=re.M | re.S):
        if name not in seen:
            seen.add(name)
            _imports(js.parent / name, seen)
    return seen


def test_results_page_preloads_every_module_it_imports(client):
    """All of job.js's module graph is fetched at once (modulepreload), not one import level
    per round trip: the page's API requests (and so its plots) wait for the whole graph."""
    frontend = Path(__file__).resolve().parents[2] / "frontend"
    page = client.get("/jobs/1").text
    preloaded = set(re.findall(r'<link rel="modulepreload" href="/static/js/([\w.]+\.js)">',
                               page))
    # the first read's module runs on its own (async, ahead of job.js): fetched at once too
    first = re.findall(r'<script type="module" async src="/static/js/([\w.]+\.js)">', page)
    assert first == ["job_first_read.js"] and page.index(first[0]) < page.index("js/job.js")
    preloaded |= set(first)
    graph = _imports(frontend / "js" / "job.js", set())
    assert {"plots.js", "api.js", "quality.js"} <= graph    # two and three levels down
    assert preloaded == graph, (f"not preloaded: {sorted(graph - preloaded)}; "
                                f"preloaded but not imported: {sorted(preloaded - graph)}")
    for name in preloaded:
        assert client.get(f"/static/js/{name}").status_code == 200
