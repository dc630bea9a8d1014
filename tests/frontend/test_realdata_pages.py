"""Real proving-ground data in the browser (issue #14), in real headless Chromium against the
real service (``vmast serve`` with its workers):

* the real nCode wheel-force files (``../shared/data/real``) upload, the event shows
  "not accelerations" with its reason and is not ticked for a run;
* a synthetic event whose channel ids are titles only shows "needs mapping"; the mapping
  dialog suggests the map from the titles, saving makes a new vehicle version, the event
  becomes "ready" and a drive-file job with it succeeds;
* the event page lists the quality flags and marks them on the channel plot;
* screenshots of every page at 1280 and 1920 px go to ``test-artifacts/``.
"""

from __future__ import annotations

import json
import urllib.request

import pytest

from tests.conftest import EXAMPLES
from tests.frontend.helpers import PageWatch
from tests.frontend.test_dashboard import assert_plot, wait_js

pytestmark = pytest.mark.browser

TITLES = ["LHF acc x", "LHF acc y", "LHF acc z", "RHF acc x", "RHF acc y", "RHF acc z",
          "Subframe rear X", "Subframe rear Y", "Subframe rear Z"]


def _post(url: str, data: bytes, ctype: str) -> dict:
    req = urllib.request.Request(url, data=data, method="POST", headers={"Content-Type": ctype})
    with urllib.request.urlopen(req, timeout=20) as r:
        return json.loads(r.read())


def _get(url: str):
    with urllib.request.urlopen(url, timeout=20) as r:
        return json.loads(r.read())


@pytest.fixture(scope="module")
def titled_event(tmp_path_factory):
    """DAC files ``lap_LHF-acc-x.dac`` …: ids are titles, not the vehicle file's 1 … 9; one
    spike on RHF acc y."""
    from vmast.io import Channel, write_dac
    from vmast.synthetic import make_event

    folder = tmp_path_factory.mktemp("titled")
    se = make_event(duration_s=12.0, seed=8)
    paths = []
    for t, c in zip(TITLES, se.event.channels, strict=True):
        data = c.data.copy()
        if t == "RHF acc y":
            data[3000] += 12 * data.std()
        p = folder / f"lap_{t.replace(' ', '-')}.dac"
        write_dac(p, Channel(t, "g", c.dt, data))
        paths.append(str(p))
    return paths


def _upload(page, files: list[str]) -> None:
    page.set_input_files("#file-input", files)
    page.click("#upload-btn")
    wait_js(page, "(() => { const s = document.getElementById('upload-status');"
                  " return s && !s.hidden && /Event |refused/.test(s.textContent); })()",
            60, "the upload to finish")


def _row_status(page, event_id: int) -> str:
    return page.evaluate(f"(() => {{ const r = document.querySelector('#events-table tr[data-event-id=\"{event_id}\"]');"
                         " return r ? r.querySelector('.status-cell').textContent : ''; })()")


def _shots(page, artifacts, name: str) -> None:
    for w in (1280, 1920):
        page.set_viewport_size({"width": w, "height": 1000})
        page.wait_for_timeout(400)
        page.screenshot(path=str(artifacts / f"realdata-{name}-{w}.png"), full_page=True)
    page.set_viewport_size({"width": 1280, "height": 1000})


def test_real_files_and_the_mapping_dialog(chromium, service, artifacts, real_data_dir,
                                           titled_event):
    base = service.url
    vehicle = _post(base + "/api/vehicles", (EXAMPLES / "pf24" / "vehicle.toml").read_bytes(),
                    "application/toml")
    _post(base + "/api/powertrains", (EXAMPLES / "pf24" / "powertrain.toml").read_bytes(),
          "application/toml")
    ctx = chromium.new_context(viewport={"width": 1280, "height": 1000})
    page = ctx.new_page()
    watch = PageWatch(page, base)
    page.goto(base + "/")
    wait_js(page, "window.vmast && window.vmast.ready", 60, "the start page")

    # 1. the real nCode wheel forces: "not accelerations", the reason, not ticked
    _upload(page, [str(p) for p in sorted(real_data_dir.glob("kerb_*.dac"))])
    kerb = next(e for e in _get(base + "/api/events") if e["name"] == "kerb")
    assert kerb["status"] == "not accelerations"
    text = _row_status(page, kerb["id"])
    assert "not accelerations" in text
    assert "6 channels in N (forces): not accelerations; a drive file needs 9 acceleration" in text
    assert not page.is_checked(f"#run-events input[value='{kerb['id']}']")
    assert "not accelerations" in page.text_content("#upload-status")

    # 2. ids that are titles only: needs mapping → map in the dialog → ready → it runs
    _upload(page, titled_event)
    lap = next(e for e in _get(base + "/api/events") if e["name"] == "lap")
    assert lap["status"] == "needs mapping"
    assert "needs mapping" in _row_status(page, lap["id"])
    assert not page.is_checked(f"#run-events input[value='{lap['id']}']")
    page.click(f"#events-table tr[data-event-id='{lap['id']}'] .map-btn")
    wait_js(page, "(() => { const d = document.getElementById('mapping-dialog');"
                  " return d && d.open && d.dataset.ready === 'true'; })()", 20, "the dialog")
    chosen = page.evaluate("Array.from(document.querySelectorAll('#mapping-dialog select[data-role=channel]'))"
                           ".map(s => s.value)")
    assert chosen == [t.replace(" ", "-") for t in TITLES]
    assert "Suggested from titles" in page.text_content("#map-basis")
    # option labels show title and id
    label = page.evaluate("document.querySelector('#mapping-dialog select[data-role=channel] option[value=\"LHF-acc-x\"]').textContent")
    assert label == "LHF acc x (LHF-acc-x) [g]"
    _shots(page, artifacts, "mapping-dialog")
    page.fill("#map-name", "PF 2.4 lab channels")
    page.click("#map-save")
    wait_js(page, "(() => { const d = document.getElementById('mapping-dialog');"
                  " return d && !d.open && d.dataset.saved; })()", 20, "the saved map")
    wait_js(page, f"document.querySelector('#events-table tr[data-event-id=\"{lap['id']}\"] .event-status')"
                  ".dataset.status === 'ready'", 20, "the event to become ready")
    assert page.is_checked(f"#run-events input[value='{lap['id']}']")
    new_vid = int(page.evaluate("document.getElementById('mapping-dialog').dataset.saved"))
    assert new_vid != vehicle["id"] and page.input_value("#run-vehicle") == str(new_vid)
    v2 = _get(base + f"/api/vehicles/{new_vid}")
    assert v2["parent_id"] == vehicle["id"] and v2["name"] == "PF 2.4 lab channels"

    # queue a drive-file job of the mapped event only; it succeeds
    boxes = page.locator("#run-events input")   # (locators: the list may be re-rendered)
    for i in range(boxes.count()):
        box = boxes.nth(i)
        if box.is_checked() and box.get_attribute("value") != str(lap["id"]):
            box.uncheck()
    page.select_option("#run-kind", "drivefile")
    page.click("#run-btn")
    wait_js(page, "(() => { const s = document.getElementById('run-status');"
                  " return s && s.dataset.kind === 'ok'; })()", 20, "the batch to queue")
    job = max((j for j in _get(base + "/api/jobs") if j["event_id"] == lap["id"]),
              key=lambda j: j["id"])
    wait_js(page, f"document.querySelector('#jobs-table tr[data-job-id=\"{job['id']}\"]')?.dataset.status === 'succeeded'",
            240, "the drive-file job")
    row = page.text_content(f"#jobs-table tr[data-job-id='{job['id']}']")
    assert "lap" in row and f"#{lap['id']}" not in row.replace(f"#{job['id']}", "")
    # a refused batch names every event that cannot run, each with its reason
    page.check(f"#run-events input[value='{kerb['id']}']")
    page.select_option("#run-vehicle", str(vehicle["id"]))
    page.click("#run-btn")
    wait_js(page, "document.querySelector('#run-status').dataset.kind === 'error'", 20,
            "the refusal")
    refused = page.text_content("#run-status")
    assert "2 of 2 event(s) cannot make a drive file" in refused
    assert "(forces): not accelerations" in refused and "'lap'): needs mapping" in refused
    _shots(page, artifacts, "index")

    # 3. the event page: flags listed and marked on the plot
    page.goto(base + f"/events/{lap['id']}")
    wait_js(page, "window.vmast && window.vmast.ready", 60, "the event page")
    assert page.text_content("#quality-summary").startswith("1 flag: 1 spike")
    first = page.locator(".quality-table tbody tr").first.inner_text()
    assert "RHF-acc-y" in first and "spike" in first
    assert page.evaluate("document.getElementById('ev-plot').dataset.flags") == "1"
    assert_plot(page, "ev-plot", 1)
    assert "ready" in page.text_content("#event-status")
    _shots(page, artifacts, "event-mapped")
    page.goto(base + f"/events/{kerb['id']}")
    wait_js(page, "window.vmast && window.vmast.ready", 60, "the kerb event page")
    assert "not accelerations" in page.text_content("#event-status")
    assert page.locator(".quality-table tbody tr").count() >= 1
    _shots(page, artifacts, "event-kerb")

    # 4. the job page and the other pages, for the screenshots
    page.goto(base + f"/jobs/{job['id']}")
    wait_js(page, "window.vmast && window.vmast.ready", 60, "the job page")
    # the drive-file report: labelled quantities, units, limits, pass / warn; the flags
    quantities = page.locator("#drivefile-quantities tbody tr[data-quantity]")
    assert quantities.count() >= 12
    rig = page.text_content("#drivefile-quantities tr[data-quantity^='Largest change']")
    assert "mm" in rig and "≤ 3 mm" in rig and ("pass" in rig or "warn" in rig)
    faults = page.text_content("#drivefile-quantities tr[data-quantity='Faults found']")
    assert "1 flag: 1 spike" in faults and "warn" in faults
    assert "quality.settings" not in page.text_content("#drivefile-report")
    assert "RHF-acc-y" in page.text_content("#drivefile-report .quality-table")
    # the correlation plot opens on a 2 s window in every panel, with the residual
    win = wait_js(page, "document.getElementById('plot-correlation').dataset.window", 30,
                  "the default zoom window")
    lo, hi = (float(x) for x in win.split(","))
    assert abs(hi - lo - 2.0) < 1e-6
    ranges = page.evaluate("(() => { const l = document.getElementById('plot-correlation')"
                           ".layout; return [1, 5, 9].map(k => l[k === 1 ? 'xaxis' : "
                           "'xaxis' + k].range); })()")
    assert all(abs(r[0] - lo) < 2e-3 and abs(r[1] - hi) < 2e-3 for r in ranges), ranges
    names = page.evaluate("Array.from(new Set(document.getElementById('plot-correlation')"
                          ".data.map(t => t.name)))")
    assert "residual (measured − rigid)" in names
    _shots(page, artifacts, "job-drivefile")
    for path, name in (("/compare", "compare"), ("/mounts", "mounts")):
        page.goto(base + path)
        wait_js(page, "window.vmast && window.vmast.ready", 60, name)
        _shots(page, artifacts, name)
    watch.assert_clean(allow=["422", "Unprocessable"])
    ctx.close()
