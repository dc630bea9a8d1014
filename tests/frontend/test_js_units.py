"""Unit tests of the dashboard's pure JavaScript helpers, run in Node (no browser needed).

The TOML reader/writer against Python's ``tomllib`` on the shipped setup files, the min/max
envelope of the zoom re-fetch, the fallback rainflow count against the ``rainflow`` package
(ASTM E1049 example and random histories), the comparison table flattening, the paired
comparison model, the damage-equivalent load and the comment-keeping design-variant edits.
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
           f"const vr = await import({json.dumps((JS / 'variants.js').as_uri())});\n"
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


def test_damage_equivalent_load_in_the_page_equals_the_core():
    from vmast.fatigue import damage_equivalent_load

    cases = [(3.2e12, {"k": 5, "ref": 1}, 1e6), (7.7e20, {"k": 3, "ref": 100}, 2e6),
             (0.0, {"k": 5, "ref": 1}, 1e6)]
    got = run_node("console.log(JSON.stringify(input.map(([d, s, n]) => "
                   "cmp.damageEquivalentLoad(d, s, n))));", cases)
    for (d, s, n), g in zip(cases, got, strict=True):
        assert g == pytest.approx(damage_equivalent_load(d, k=s["k"], ref=s["ref"],
                                                         equivalent_cycles=n), rel=1e-14)


def test_paired_model_tables():
    raw = {"settings": {"k": 5.0}, "schedule": {"name": "s", "events": [{"event": "a"},
                                                                         {"event": "b"}]},
           "axes": {"varies": ["design"]},
           "channels": [{"channel": "F_A_z", "units": "N"}],
           "groups": [{"key": "g1", "vehicle": {"vehicle_id": 1, "label": "#1 car"},
                       "parameter_set": {"label": "accurate preset (default)"},
                       "designs": [{"powertrain_id": 1, "label": "basic v1 (#1)", "is_baseline": True},
                                   {"powertrain_id": 2, "label": "soft v1 (#2)", "is_baseline": False}],
                       "events": [{"event_id": 5, "event": "a"}, {"event_id": 6, "event": "b"}],
                       "per_event": [
                           {"event_id": 5, "powertrain_id": 1, "job_id": 1, "channels": {"F_A_z": {"ratio_del": 1.0}}},
                           {"event_id": 5, "powertrain_id": 2, "job_id": 2, "channels": {"F_A_z": {"ratio_del": 0.5}}},
                           {"event_id": 6, "powertrain_id": 1, "job_id": 3, "channels": {"F_A_z": {"ratio_del": 1.0}}},
                           {"event_id": 6, "powertrain_id": 2, "job_id": 4, "channels": {"F_A_z": {"ratio_del": 0.8}}}],
                       "schedule": [
                           {"powertrain_id": 1, "channels": {"F_A_z": {"del": 10.0, "damage": 1e5, "ratio_del": 1.0, "units": "N",
                                                                      "shares": {"a": 70.0, "b": 30.0}}}},
                           {"powertrain_id": 2, "channels": {"F_A_z": {"del": 6.0, "damage": 7.8e3, "ratio_del": 0.6, "units": "N",
                                                                      "shares": {"a": 40.0, "b": 60.0}}}}]}]}
    got = run_node("const m = cmp.pairedModel(input); console.log(JSON.stringify({"
                   "cols: m.columns.map(c => [c.label, c.baseline]),"
                   "del: m.delRows.map(r => [r.label, r.cells.F_A_z.del, r.cells.F_A_z.ratio]),"
                   "ev: m.events.map(e => [e.event, e.baselineLabel, e.ratios.map(r => [r.label, r.values.F_A_z])]),"
                   "sh: m.shares.map(s => [s.label, s.total]), order: m.scheduleEvents}));", raw)
    assert got["cols"] == [["basic v1 (#1)", True], ["soft v1 (#2)", False]]
    assert got["del"] == [["basic v1 (#1)", 10.0, 1.0], ["soft v1 (#2)", 6.0, 0.6]]
    # per event: only the non-baseline design, against the baseline on that event
    assert got["ev"] == [["a", "basic v1 (#1)", [["soft v1 (#2)", 0.5]]],
                         ["b", "basic v1 (#1)", [["soft v1 (#2)", 0.8]]]]
    assert got["sh"] == [["basic v1 (#1)", 100.0], ["soft v1 (#2)", 100.0]]
    assert got["order"] == ["a", "b"]


def test_variant_scaling_keeps_comments_and_scales_only_the_chosen():
    text = (EXAMPLES / "pf24" / "powertrain.toml").read_text()
    got = run_node("const r = vr.scaleMountArrays(input, {what: 'stiffness', mounts: ['A', 'B'],"
                   " axes: 'z', factor: 1.2});"
                   "const d = vr.scaleMountArrays(r.text, {what: 'damping', mounts: ['C'],"
                   " axes: 'xy', factor: 0.5});"
                   "const n = vr.setTomlName(d.text, 'PF 2.4 stiff front z');"
                   "console.log(JSON.stringify({text: n, changed: [...r.changed, ...d.changed],"
                   " skipped: vr.scaleMountArrays(input, {mounts: ['Q']}).skipped,"
                   " name: vr.variantName('PF 2.4 basic', {mounts: ['A', 'B'], axes: 'z', factor: 1.2})}));",
                   text)
    new = tomllib.loads(got["text"])
    old = tomllib.loads(text)
    assert new["name"] == "PF 2.4 stiff front z"
    assert new["mounts"]["A"]["stiffness_n_per_mm"] == [2000.0, 2000.0, 2400.0]
    assert new["mounts"]["B"]["stiffness_n_per_mm"] == [2000.0, 2000.0, 2400.0]
    assert new["mounts"]["C"]["stiffness_n_per_mm"] == old["mounts"]["C"]["stiffness_n_per_mm"]
    assert new["mounts"]["C"]["damping_n_s_per_mm"] == [7.5, 7.5, 15.0]
    assert new["mounts"]["A"]["damping_n_s_per_mm"] == old["mounts"]["A"]["damping_n_s_per_mm"]
    for key in ("mass_kg", "cm_mm", "inertia_kg_mm2"):
        assert new[key] == old[key]
    # every comment line and trailing comment is still there, in order
    comments = [ln[ln.index("#"):] for ln in text.splitlines() if "#" in ln]
    assert [ln[ln.index("#"):] for ln in got["text"].splitlines() if "#" in ln] == comments
    assert len(got["text"].splitlines()) == len(text.splitlines())
    assert got["changed"] == ["A.z 2000 → 2400", "B.z 2000 → 2400", "C.x 15 → 7.5",
                              "C.y 15 → 7.5"]
    assert got["skipped"] == ["Q"]
    assert got["name"] == "PF 2.4 basic, mounts A B z +20 % stiffness"


def test_binary_channel_answer_decoded_as_the_json_one():
    """channel_binary.js reads what backend/api/channel_binary.py writes: the same numbers
    (bit for bit, as repr round-trips them), non-finite samples as JSON's null."""
    import base64

    from backend.api.channel_binary import binary_channels

    rng = np.random.default_rng(4)
    chans = [{"name": f"c{i}", "units": "N", "envelope": True, "n": 1000, "dt": 1 / 512,
              "stats": {"max": 1.0, "min": -1.0, "rms": 0.5},
              "t": np.sort(rng.uniform(0, 30, k)), "y": rng.standard_normal(k) * 10 ** i}
             for i, k in enumerate((5, 0, 377))]
    chans[2]["y"][[3, 7]] = [np.nan, np.inf]
    body = binary_channels({"job_id": 3, "group": "loads"}, chans).body
    got = run_node(
        f"const cb = await import({json.dumps((JS / 'channel_binary.js').as_uri())});\n"
        "const b = Uint8Array.from(Buffer.from(input, 'base64'));\n"
        "const r = cb.decodeChannels(b.buffer);\n"
        "let bad = null; try { cb.decodeChannels(new Uint8Array([1, 2, 3, 4, 0, 0, 0, 0]).buffer); }"
        " catch (e) { bad = e.message; }\n"
        "console.log(JSON.stringify({ ...r, bad }));", base64.b64encode(body).decode())
    assert got.pop("bad") == "not a binary channel answer"
    assert got["job_id"] == 3 and got["group"] == "loads"
    assert [c["name"] for c in got["channels"]] == ["c0", "c1", "c2"]
    for c, want in zip(got["channels"], chans, strict=True):
        assert "points" not in c and "nonfinite" not in c
        assert c["t"] == want["t"].tolist()
        assert c["y"] == [v if np.isfinite(v) else None for v in want["y"].tolist()]
        assert c["stats"] == want["stats"] and c["units"] == "N"
