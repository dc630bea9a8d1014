"""Mount geometry in the dashboard (real service, real Chromium): the powertrain form edits
mount angles, coupled 3×3 matrices and torque rods; the 3-D layout plot shows the mounts' axes
and the rods; the job page plots the rod's loads beside the mounts'. Screenshots at 1280 and
1920 px go to ``test-artifacts/``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.conftest import EXAMPLES
from tests.frontend.helpers import PageWatch
from tests.frontend.test_dashboard import assert_plot, screenshot, wait_js

pytestmark = pytest.mark.browser

PF24 = EXAMPLES / "pf24"


def _layout(page):
    return page.evaluate("""(() => { const d = document.getElementById('mount-layout');
        if (!d || !d.data) return null;
        return { rendered: d.dataset.rendered, names: d.data.map(t => t.name),
                 types: d.data.map(t => t.type),
                 rods: (d.data.find(t => t.name === 'torque rods') || {x: []}).x.filter(v => v !== null),
                 zaxis: d.data.find(t => t.name === 'mount z axis') };
    })()""")


def _post_json(page, path, body):
    return page.evaluate("""async ([path, body]) => {
        const r = await fetch(path, {method: 'POST', headers: {'Content-Type': 'application/json'},
                                     body: JSON.stringify(body)});
        return {status: r.status, body: await r.json()};
    }""", [path, body])


def test_powertrain_form_edits_angles_matrices_and_rods(chromium, service, artifacts):
    ctx = chromium.new_context(viewport={"width": 1280, "height": 900})
    page = ctx.new_page()
    watch = PageWatch(page, service.url)
    page.goto(service.url + "/")
    wait_js(page, "window.vmast && window.vmast.ready", 30, "the start page")
    page.click("#setups [data-kind=powertrains]")
    page.set_input_files("#setup-file", str(PF24 / "powertrain-torque-rod.toml"))
    # the form shows the file's mount angles, the coupled matrix as a grid and the rod
    key = '#setup-form input[data-key="{}"]'.format
    assert float(page.input_value(key("mounts.A.axes_deg[1]"))) == 30.0
    assert float(page.input_value(key("mounts.B.stiffness_matrix_n_per_mm[1][2]"))) == 80.0
    assert page.input_value(key("links.R.chassis_point")) == "R"
    assert float(page.input_value(key("links.R.stiffness_n_per_mm"))) == 800.0
    # the layout: mounts, their three axes, the rod, the centre of mass
    wait_js(page, "document.getElementById('mount-layout').dataset.rendered === 'ok'", 20,
            "the mount layout")
    lay = _layout(page)
    assert lay["names"] == ["mounts", "mount x axis", "mount y axis", "mount z axis",
                            "torque rods", "centre of mass"]
    assert set(lay["types"]) == {"scatter3d"}
    assert lay["rods"] == [250.0, 420.0]
    # mount A's z axis is inclined 30° about y: its end is 120 mm · (sin 30°, 0, cos 30°) away
    z = lay["zaxis"]
    assert z["x"][1] - z["x"][0] == pytest.approx(120 * np.sin(np.pi / 6), abs=1e-9)
    assert z["z"][1] - z["z"][0] == pytest.approx(120 * np.cos(np.pi / 6), abs=1e-9)

    # edit: the coupling term (both halves, symmetric), mount B inclined by 10° of yaw
    page.fill(key("mounts.B.stiffness_matrix_n_per_mm[0][1]"), "60")
    page.fill(key("mounts.B.stiffness_matrix_n_per_mm[1][0]"), "60")
    page.select_option("#geometry-mount", "B")
    page.click("#geometry-incline")
    page.fill(key("mounts.B.axes_deg[0]"), "10")
    toml = page.input_value("#setup-toml")
    assert "stiffness_matrix_n_per_mm = [[700, 60, 0], [60, 450, 80], [0, 80, 1600]]" in toml
    assert "axes_deg = [10, 0, 0]" in toml
    # the layout follows the form: B's x axis now turned by 10° about z
    wait_js(page, "(() => { const d = document.getElementById('mount-layout').data[1]; "
            "return Math.abs((d.y[4] - d.y[3]) - 120 * Math.sin(Math.PI / 18)) < 1e-9; })()", 10,
            "the layout to follow the form")
    screenshot(page, artifacts, "mount-layout-1280")
    page.locator("#setups").screenshot(path=str(artifacts / "mount-layout-setups-1280.png"))
    page.set_viewport_size({"width": 1920, "height": 1000})
    page.wait_for_timeout(400)
    screenshot(page, artifacts, "mount-layout-1920")
    page.locator("#setups").screenshot(path=str(artifacts / "mount-layout-setups-1920.png"))
    page.set_viewport_size({"width": 1280, "height": 900})
    page.fill("#setup-name", "PF 2.4 torque rod, B coupled 60")
    page.click("#setup-save")
    wait_js(page, "document.querySelector('#setup-status').dataset.kind === 'ok'", 10, "saving")
    saved = service.get("/api/powertrains")[-1]["data"]
    assert saved["mounts"]["B"]["stiffness_matrix_n_per_mm"][0] == [700.0, 60.0, 0.0]
    assert saved["mounts"]["B"]["axes_deg"] == [10.0, 0.0, 0.0]
    assert saved["links"]["R"]["chassis_mm"] == [420.0, -60.0, 10.0]

    # the basic design: couple mount A's rates, replace mount C by a rod following C's channels
    page.set_input_files("#setup-file", str(PF24 / "powertrain.toml"))
    page.select_option("#geometry-mount", "A")
    page.click("#geometry-couple")
    assert float(page.input_value(key("mounts.A.stiffness_matrix_n_per_mm[2][2]"))) == 2000.0
    assert page.query_selector(key("mounts.A.stiffness_n_per_mm[0]")) is None
    page.select_option("#geometry-mount", "C")
    page.click("#geometry-rod")
    assert page.input_value(key("links.rod_C.chassis_point")) == "C"
    assert page.query_selector(key("mounts.C.location_mm[0]")) is None
    assert "replaced by a torque rod" in page.text_content("#setup-status")
    wait_js(page, "(() => { const d = document.getElementById('mount-layout'); return d.data && "
            "d.data.some(t => t.name === 'torque rods'); })()", 10, "the rod in the layout")
    page.fill("#setup-name", "PF 2.4 rod instead of C")
    page.click("#setup-save")
    wait_js(page, "document.querySelector('#setup-status').textContent.includes('Saved')", 10)
    saved = service.get("/api/powertrains")[-1]["data"]
    assert set(saved["mounts"]) == {"A", "B"} and saved["links"]["rod_C"]["chassis_point"] == "C"
    assert saved["mounts"]["A"]["stiffness_matrix_n_per_mm"][0] == [2000.0, 0.0, 0.0]
    # a non-symmetric matrix is refused by the server, naming the key and the value
    page.fill(key("mounts.A.stiffness_matrix_n_per_mm[0][1]"), "5")
    page.click("#setup-save")
    wait_js(page, "document.querySelector('#setup-status').dataset.kind === 'error'", 10)
    msg = page.text_content("#setup-status")
    assert "stiffness_matrix_n_per_mm" in msg and "symmetric" in msg, msg
    watch.assert_clean(allow=["status of 4"])       # the refused save answers 422
    ctx.close()


def test_job_page_plots_rod_loads_beside_mount_loads(chromium, service, artifacts, tmp_path):
    from tests.backend.factories import synthetic_dac_files

    ctx = chromium.new_context(viewport={"width": 1280, "height": 900})
    page = ctx.new_page()
    watch = PageWatch(page, service.url)
    page.goto(service.url + "/")
    wait_js(page, "window.vmast && window.vmast.ready", 30, "the start page")
    files = []
    for name, data in synthetic_dac_files(name="rodlap", duration_s=8.0, fs_hz=256.0):
        p = tmp_path / name
        p.write_bytes(data)
        files.append(str(p))
    page.set_input_files("#file-input", files)
    page.click("#upload-btn")
    page.wait_for_selector("#upload-status[data-kind=ok]", timeout=30_000)
    ids = {}
    for kind, f in (("vehicles", "vehicle-torque-rod.toml"),
                    ("powertrains", "powertrain-torque-rod.toml")):
        r = page.evaluate("""async ([url, text]) => { const r = await fetch(url, {method: 'POST',
            headers: {'Content-Type': 'application/toml'}, body: text});
            return {status: r.status, body: await r.json()}; }""",
                          [f"/api/{kind}", (PF24 / f).read_text()])
        assert r["status"] == 201, r
        ids[kind] = r["body"]["id"]
    ev = service.get("/api/events")
    ev_id = (ev if isinstance(ev, list) else ev["events"])[-1]["id"]
    r = _post_json(page, "/api/jobs", {"kind": "full", "event_ids": [ev_id],
                                       "vehicle_id": ids["vehicles"],
                                       "powertrain_ids": [ids["powertrains"]]})
    assert r["status"] == 202, json.dumps(r)
    job_id = r["body"]["jobs"][0]["id"]
    page.goto(f"{service.url}/jobs/{job_id}")
    wait_js(page, "window.vmast && window.vmast.ready", 180, "the results page")
    assert page.eval_on_selector_all('.plot[data-rendered="error"]', "n => n.length") == 0
    assert_plot(page, "plot-loads", 6)             # mounts A, B × x, y, z
    assert_plot(page, "plot-deflections", 6)
    rod = assert_plot(page, "plot-rod-loads", 1)
    assert_plot(page, "plot-rod-lengths", 1)
    assert rod["traces"] == 1
    names = page.evaluate("document.getElementById('plot-loads').data.map(t => t.name)")
    assert not any("R" == n or n.endswith(" R") for n in names), names
    rows = page.eval_on_selector_all("#bushings .fig-numbers tbody tr",
                                     "rs => rs.map(r => r.innerText)")
    assert any(r.startswith("rod R") for r in rows), rows
    # the rod's plots zoom with the mounts'
    page.evaluate("Plotly.relayout('plot-loads', {'xaxis.range': [3.0, 4.0]})")
    wait_js(page, "(() => { const r = document.getElementById('plot-rod-loads')._fullLayout"
            ".xaxis.range; return Math.abs(r[0] - 3) < 1e-6 && Math.abs(r[1] - 4) < 1e-6; })()",
            20, "the rod plot to follow the zoom")
    page.evaluate("Plotly.relayout('plot-loads', {'xaxis.autorange': true})")
    page.wait_for_timeout(500)
    page.evaluate("document.getElementById('bushings').scrollIntoView()")
    screenshot(page, artifacts, "job-rod-1280")
    page.locator("#bushings").screenshot(path=str(artifacts / "job-rod-bushings-1280.png"))
    heights = ("Object.fromEntries([...document.querySelectorAll('.js-plotly-plot')].map(d =>"
               " [d.id, [d._fullLayout.height, Math.round(d.getBoundingClientRect().height)]]))")
    before = page.evaluate(heights)
    page.set_viewport_size({"width": 1920, "height": 1000})
    page.wait_for_timeout(500)
    # a wider window widens the plots and keeps their heights (Plotly's responsive resize
    # used to shrink every plot drawn with a layout height to the div's 120 px min-height)
    after = page.evaluate(heights)
    assert after == before and all(h >= 200 for h, _ in after.values()), (before, after)
    screenshot(page, artifacts, "job-rod-1920")
    page.locator("#bushings").screenshot(path=str(artifacts / "job-rod-bushings-1920.png"))
    watch.assert_clean()
    ctx.close()
