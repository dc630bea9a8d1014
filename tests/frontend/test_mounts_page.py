"""The mount-fits page in real headless Chromium against the real service (``vmast serve`` with
its workers): upload a bushing test, fit it as a job, see the plot and the error table, put the
fitted model into the PF 2.4 design as a new version; bad data is refused with the file, row and
column named. Screenshots at 1280 and 1920 px go to ``test-artifacts/``."""

from __future__ import annotations

import json
import urllib.request

import pytest

from tests.conftest import EXAMPLES
from tests.frontend.helpers import PageWatch
from tests.frontend.test_dashboard import assert_plot, wait_js

pytestmark = pytest.mark.browser

TESTS = EXAMPLES / "mount-tests"


def _post_toml(url: str, text: str) -> dict:
    req = urllib.request.Request(url, data=text.encode(), method="POST",
                                 headers={"Content-Type": "application/toml"})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read())


def test_mount_fit_page(chromium, service, artifacts, tmp_path):
    pt = _post_toml(service.url + "/api/powertrains", (EXAMPLES / "pf24" /
                                                       "powertrain.toml").read_text())
    ctx = chromium.new_context(viewport={"width": 1280, "height": 900})
    page = ctx.new_page()
    watch = PageWatch(page, service.url)
    page.goto(service.url + "/mounts")
    wait_js(page, "window.vmast && window.vmast.ready", what="the page to load")

    # bad data: refused, named, nothing stored
    bad = tmp_path / "lab.csv"
    bad.write_text("frequency_hz, amplitude_mm, stiffness_n_per_mm, loss_angle_deg\n"
                   "1, 0.5, 500, 5\n2, 0.5, 510, 95\n")
    page.set_input_files("#mt-files", str(bad))
    page.click("#mt-upload")
    msg = wait_js(page, "(() => { const s = document.getElementById('mt-status');"
                        " return s.dataset.kind === 'error' && s.textContent; })()",
                  what="the refusal")
    assert "lab.csv: row 3, column loss_angle_deg: 95" in msg
    assert page.locator("#mt-table tbody tr[data-id]").count() == 0

    page.set_input_files("#mt-files", str(TESTS / "rubber-z.csv"))
    page.fill("#mt-name", "front rubber z")
    page.click("#mt-upload")
    wait_js(page, "document.querySelectorAll('#mt-table tbody tr[data-id]').length === 1",
            what="the stored test")
    assert "40" in page.locator("#mt-table tbody tr").first.inner_text()
    page.fill("#fit-maxwell", "3")
    page.fill("#fit-slip", "2")
    page.fill("#fit-holdout", "0.3")
    page.click("#fit-run")
    wait_js(page, "document.getElementById('fit-plot').dataset.rendered === 'ok'", 240,
            what="the fit plot")
    f = assert_plot(page, "fit-plot", 16)     # 4 amplitudes × 2 panels × (test, model)
    assert f["xticks"] > 0
    rows = page.locator("#fit-errors tbody tr")
    assert rows.count() == 4
    held = rows.nth(3).inner_text()
    assert held.startswith("held out") and "0.3" in held
    worst = [abs(float(rows.nth(i).locator("td").nth(4).inner_text())) for i in range(3)]
    assert max(worst) < 2.0
    assert "slip 2" in page.locator("#fit-params").inner_text()
    assert "[mounts.A.dynamic.z]" in page.locator("#fit-toml").inner_text() or \
        "mounts.A.dynamic.z" in page.locator("#fit-toml").inner_text()
    page.screenshot(path=str(artifacts / "mounts-1280.png"), full_page=True)

    # into the PF 2.4 design, mount B, as a new version
    page.select_option("#ins-pt", str(pt["id"]))
    page.fill("#ins-mount", "B")
    page.click("#ins-run")
    text = wait_js(page, "(() => { const s = document.getElementById('ins-status');"
                         " return !s.hidden && s.textContent; })()", what="the insert")
    assert "v2" in text and "mounts.B.dynamic.z set" in text, text
    with urllib.request.urlopen(service.url + "/api/powertrains", timeout=5) as r:
        designs = json.loads(r.read())
    v2 = [d for d in designs if d["version"] == 2]
    assert v2 and "slip" in v2[0]["data"]["mounts"]["B"]["dynamic"]["z"]

    page.set_viewport_size({"width": 1920, "height": 1000})
    page.screenshot(path=str(artifacts / "mounts-1920.png"), full_page=True)
    watch.assert_clean(allow=["422"])

    # shake a drive file with the new version: the job page says which mounts are dynamic
    import time

    import httpx

    from tests.backend.factories import drive_rpc3_file

    fn, data = drive_rpc3_file(n=1024)
    ev = httpx.post(service.url + "/api/events",
                    files=[("files", (fn, data, "application/octet-stream"))], timeout=30).json()
    job = httpx.post(service.url + "/api/jobs", json={
        "kind": "shake", "event_ids": [ev["id"]], "powertrain_ids": [v2[0]["id"]]},
        timeout=30).json()["jobs"][0]
    t_end = time.monotonic() + 600
    while time.monotonic() < t_end:
        j = httpx.get(f"{service.url}/api/jobs/{job['id']}", timeout=10).json()
        if j["status"] in ("succeeded", "failed"):
            break
        time.sleep(0.5)
    assert j["status"] == "succeeded", j
    page2 = ctx.new_page()
    watch2 = PageWatch(page2, service.url)
    page2.goto(f"{service.url}/jobs/{job['id']}")
    wait_js(page2, "window.vmast && window.vmast.ready", 120, what="the job page")
    note = page2.locator("#dynamic-mounts").inner_text()
    assert note.startswith("Dynamic mounts") and "B z: " in note and "Maxwell" in note, note
    assert "A z" not in note
    page2.screenshot(path=str(artifacts / "mounts-job-1280.png"), full_page=True)
    watch2.assert_clean()
    ctx.close()
