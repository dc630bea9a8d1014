"""Unit tests of the dashboard's pure JavaScript helpers, run in Node (no browser needed).

The TOML reader/writer against Python's ``tomllib`` on the shipped setup files, the min/max
envelope of the zoom re-fetch, the fallback rainflow count against the ``rainflow`` package
(ASTM E1049 example and random histories) and the comparison table flattening.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tomllib

import numpy as np
import pytest
import rainflow as rf

from tests.conftest import EXAMPLES, ROOT

JS = ROOT / "frontend" / "js"


def run_node(body: str, payload: object) -> object:
    """Run an ES-module snippet with ``input`` bound to ``payload``; it prints JSON."""
    node = shutil.which("node")
    if node is None:   # a developer tool, not a service: plain skip (the browser tests cover it)
        pytest.skip("Node.js not found: the dashboard's JS unit tests need `node`")
    src = (f"const input = {json.dumps(payload)};\n"
           f"const util = await import({json.dumps((JS / 'util.js').as_uri())});\n"
           f"const plots = await import({json.dumps((JS / 'plots.js').as_uri())});\n"
           f"const rfl = await import({json.dumps((JS / 'rainflow.js').as_uri())});\n"
           f"const cmp = await import({json.dumps((JS / 'compare_model.js').as_uri())});\n"
           + body)
    out = subprocess.run([node, "--input-type=module"], input=src, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.parametrize("name", ["vehicle.toml", "powertrain.toml"])
def test_toml_reader_matches_tomllib(name):
    text = (EXAMPLES / "pf24" / name).read_text()
    got = run_node("console.log(JSON.stringify(util.parseToml(input)));", text)
    assert got == tomllib.loads(text)


@pytest.mark.parametrize("name", ["vehicle.toml", "powertrain.toml"])
def test_toml_writer_round_trips(name):
    data = tomllib.loads((EXAMPLES / "pf24" / name).read_text())
    text = run_node("console.log(JSON.stringify(util.toToml(input)));", data)
    assert tomllib.loads(text) == data
    # and the page's own reader reads it back too
    again = run_node("console.log(JSON.stringify(util.parseToml(input)));", text)
    assert again == data


def test_toml_reader_multiline_arrays_comments_and_errors():
    text = 'name = "a # not a comment"\nx = [\n  1.0,  # one\n  2.5,\n]\n[t.u]\nk = true\n'
    assert run_node("console.log(JSON.stringify(util.parseToml(input)));", text) == \
        {"name": "a # not a comment", "x": [1.0, 2.5], "t": {"u": {"k": True}}}
    msg = run_node("try { util.parseToml(input); console.log('null'); } catch (e) "
                   "{ console.log(JSON.stringify(e.message)); }", "a = 1\nb = what\n")
    assert "line 2" in msg and "what" in msg


def test_envelope_keeps_extremes_and_size():
    rng = np.random.default_rng(1)
    y = rng.standard_normal(10_000)
    y[1234], y[8765] = 9.0, -9.0
    t = np.arange(y.size) / 512.0
    got = run_node("const e = plots.envelope(input.t, input.y, input.t0, input.t1, 400);"
                   "console.log(JSON.stringify(e));",
                   {"t": t.tolist(), "y": y.tolist(), "t0": None, "t1": None})
    assert len(got["y"]) <= 400 and not got["exact"]
    assert max(got["y"]) == 9.0 and min(got["y"]) == -9.0
    assert got["t"] == sorted(got["t"])
    # a window that holds fewer samples than points: every sample of the window, exactly
    win = run_node("const e = plots.envelope(input.t, input.y, 2.0, 2.5, 400);"
                   "console.log(JSON.stringify(e));", {"t": t.tolist(), "y": y.tolist()})
    assert win["exact"]
    i0, i1 = int(2.0 * 512) - 1, int(2.5 * 512) + 1
    assert win["y"] == y[i0:i1].tolist()   # one sample either side of the window


def test_normalize_series_accepts_api_answers():
    got = run_node(
        "console.log(JSON.stringify([plots.normalizeSeries(input[0]), "
        "plots.normalizeSeries(input[1])].map(s => ({t: s.t, y: s.y, env: s.envelope, "
        "units: s.units, stats: s.stats}))));",
        [{"t": [0, 1], "y": [3, 4], "envelope": True, "n": 100, "units": "N",
          "stats": {"rms": 2.0, "max": 5, "min": -1}},
         {"data": [1, 2, 3], "dt": 0.5, "t0": 10, "units": "g"}])
    assert got[0] == {"t": [0, 1], "y": [3, 4], "env": True, "units": "N",
                      "stats": {"rms": 2.0, "max": 5, "min": -1}}
    assert got[1]["t"] == [10, 10.5, 11] and got[1]["y"] == [1, 2, 3] and not got[1]["env"]


def _counts(cycles):
    out: dict[float, float] = {}
    for rng_, cnt in cycles:
        key = round(float(rng_), 9)
        out[key] = out.get(key, 0.0) + float(cnt)
    return out


def test_rainflow_astm_example():
    x = [-2, 1, -3, 5, -1, 3, -4, 4, -2]   # ASTM E1049-85 Fig. 6
    got = run_node("console.log(JSON.stringify(rfl.rainflow(input).map(c => [c.range, c.count])));",
                   x)
    assert _counts(got) == {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}
    assert _counts(got) == _counts(rf.count_cycles(x))


def test_rainflow_matches_the_rainflow_package_on_random_histories():
    rng = np.random.default_rng(7)
    xs = [np.cumsum(rng.standard_normal(n)).round(6).tolist() for n in (50, 500, 3000)]
    got = run_node("console.log(JSON.stringify(input.map(x => "
                   "rfl.rainflow(x).map(c => [c.range, c.count]))));", xs)
    for x, g in zip(xs, got, strict=True):
        want = _counts(rf.count_cycles(x))
        have = _counts(g)
        assert have.keys() == want.keys()
        assert all(have[k] == pytest.approx(want[k]) for k in want)


def test_compare_answer_flattened():
    raw = {"baseline_job_id": 1, "settings": {"k": 5.0},
           "jobs": [{"job_id": 1, "event": "lap", "powertrain": "PF v1", "label": "lap / PF v1"},
                    {"job_id": 2, "event": "lap", "powertrain": "PF v2", "label": "lap / PF v2"}],
           "channels": [{"channel": "F_A_z", "units": "N", "jobs": [
               {"job_id": 1, "pseudo_damage": 2.0, "rms": 1.0},
               {"job_id": 2, "pseudo_damage": 3.0, "rms": 1.5}]}],
           "sim_vs_test": []}
    got = run_node("const d = cmp.normalizeCompare(input);"
                   "console.log(JSON.stringify({jobs: d.jobs.map(j => [j.id, j.label]),"
                   " rows: d.rows.map(r => [r.channel, r.job_id, r.pseudo_damage])}));", raw)
    assert got == {"jobs": [["1", "lap / PF v1"], ["2", "lap / PF v2"]],
                   "rows": [["F_A_z", "1", 2.0], ["F_A_z", "2", 3.0]]}
