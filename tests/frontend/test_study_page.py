"""The study page in headless Chromium against the real service: a 2-variable study shows its
scatter plots, Pareto front, parallel coordinates and best design (with its modal table); a
DEL study's best design opens in compare beside the baseline. No console errors."""

from __future__ import annotations

import json
import time
import urllib.request

import pytest

from tests.backend.factories import PF24, synthetic_dac_files
from tests.frontend.helpers import PageWatch
from tests.frontend.test_dashboard import assert_plot, screenshot, wait_js

STUDY = """
name = "page: two rates"
powertrain = "{pt}"
seed = 3
[[variables]]
path = "mounts.A.stiffness_n_per_mm[2]"
min = 1000.0
max = 4000.0
[[variables]]
path = "mounts.B.stiffness_n_per_mm[2]"
min = 1000.0
max = 4000.0
[sampling]
method = "grid"
points = 6
[[objectives]]
kind = "frequency"
mode = 1
target_hz = 17.5
[[objectives]]
kind = "decoupling"
direction = "roll"
"""


def call(svc, path: str, body: bytes | None = None, ctype: str = "application/json",
         method: str | None = None) -> dict:
    req = urllib.request.Request(svc.url + path, data=body, method=method)
    if body is not None:
        req.add_header("Content-Type", ctype)
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


def upload(svc, files: list[tuple[str, bytes]], name: str) -> int:
    boundary = "vmastboundary42"
    parts = [f"--{boundary}\r\nContent-Disposition: form-data; name=\"name\"\r\n\r\n{name}\r\n"
             .encode()]
    for fn, data in files:
        parts.append(f"--{boundary}\r\nContent-Disposition: form-data; name=\"files\"; "
                     f"filename=\"{fn}\"\r\nContent-Type: application/octet-stream\r\n\r\n"
                     .encode() + data + b"\r\n")
    parts.append(f"--{boundary}--\r\n".encode())
    return call(svc, "/api/events", b"".join(parts),
                f"multipart/form-data; boundary={boundary}")["id"]


def wait_study(svc, sid: int, timeout: float = 180.0) -> dict:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        st = svc.get(f"/api/studies/{sid}")
        if st["status"] in ("succeeded", "failed", "cancelled"):
            return st
        time.sleep(0.3)
    raise AssertionError(f"study {sid} did not finish: {st}")


@pytest.fixture(scope="module")
def setups(service):
    pt = call(service, "/api/powertrains", (PF24 / "powertrain.toml").read_bytes(),
              "application/toml")
    veh = call(service, "/api/vehicles", (PF24 / "vehicle.toml").read_bytes(),
               "application/toml")
    return {"powertrain_id": pt["id"], "vehicle_id": veh["id"], "name": pt["name"]}


def open_study(chromium, service, sid: int, width: int):
    ctx = chromium.new_context(viewport={"width": width, "height": 900})
    page = ctx.new_page()
    watch = PageWatch(page, service.url)
    page.goto(f"{service.url}/studies/{sid}")
    wait_js(page, "window.vmast && window.vmast.ready && window.vmast.pending === 0", 60.0,
            "the study page")
    return ctx, page, watch


def test_two_variable_study_page(chromium, service, setups, artifacts):
    st = call(service, "/api/studies", STUDY.format(pt=setups["name"]).encode(),
              "application/toml")
    st = wait_study(service, st["id"])
    assert st["status"] == "succeeded", st
    doc = service.get(f"/api/studies/{st['id']}/designs")
    for width in (1280, 1920):
        ctx, page, watch = open_study(chromium, service, st["id"], width)
        try:
            for i in range(2):  # one scatter plot per variable
                f = assert_plot(page, f"plot-scatter-{i}", 2)
                assert f["points"][0] == 36
            assert_plot(page, "plot-pareto", 2)
            # parallel coordinates: one polyline per feasible design over 2 variables + 2
            # objectives (parcoords with WebGL, SVG lines in headless Chromium)
            pc = page.evaluate("""() => { const d = document.getElementById('plot-parcoords');
                return d.data[0].type === 'parcoords' ? d.data[0].dimensions.length
                  : d.data.reduce((n, t) => n + t.x.filter(v => v === null).length, 0); }""")
            assert pc in (4, 36)
            assert page.locator('#plot-parcoords .no-webgl').count() == 0
            # axis titles carry units
            titles = page.evaluate("""() => Array.from(document.querySelectorAll(
                '#plot-scatter-0 .xtitle, #plot-scatter-0 .ytitle')).map(n => n.textContent)""")
            assert any("[N/mm]" in t for t in titles) and any("[Hz]" in t for t in titles)
            # the best designs: the Pareto set of the API, the first with its modal table
            rows = page.locator("#best-designs tbody tr")
            assert rows.count() == len(doc["best"]) + 1  # + the baseline row
            first = doc["designs"][doc["best"][0]]
            assert page.locator("#best-designs tbody tr").nth(1).locator("td").first \
                .inner_text().startswith(f"design {first['index']}")
            modal = page.locator("#modal-best tbody tr")
            assert modal.count() == 6
            f1 = float(modal.first.locator("td").nth(1).inner_text())
            assert f1 == pytest.approx(first["modal"]["frequencies_hz"][0], rel=1e-3)
            assert page.locator("#best-card h2").inner_text().startswith("Pareto set")
            screenshot(page, artifacts, f"study-{width}")
            watch.assert_clean()
        finally:
            ctx.close()


def test_del_study_opens_in_compare(chromium, service, setups, artifacts):
    eid = upload(service, synthetic_dac_files(name="ride", seed=5), "ride")
    req = {"study": STUDY.format(pt=setups["name"]).replace("points = 6", "points = 2")
           + '[[objectives]]\nkind = "del"\nchannel = "F_A_z"\n',
           "vehicle_id": setups["vehicle_id"],
           "schedule": {"name": "ride only", "events": [{"event": "ride", "repeats": 50.0}]},
           "events": {"ride": eid}}
    st = call(service, "/api/studies", json.dumps(req).encode())
    st = wait_study(service, st["id"], timeout=300)
    assert st["status"] == "succeeded", st
    doc = service.get(f"/api/studies/{st['id']}/designs")
    ctx, page, watch = open_study(chromium, service, st["id"], 1280)
    try:
        link = page.locator("#best-designs a.compare-link").first
        href = link.get_attribute("href")
        best = doc["designs"][doc["best"][0]]
        assert href == f"/compare?job_ids={doc['baseline']['jobs'][0]},{best['jobs'][0]}"
        screenshot(page, artifacts, "study-del-1280")
        link.click()
        page.wait_for_url("**/compare?job_ids=*")
        wait_js(page, "!!(window.vmast && window.vmast.plots && "
                "window.vmast.plots['plot-del'])", 60.0, "the compare plot")
        assert_plot(page, "plot-del", 1)
        watch.assert_clean()
    finally:
        ctx.close()
