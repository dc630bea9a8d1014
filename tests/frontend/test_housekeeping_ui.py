"""Deletion and disk use on the pages, in real headless Chromium against ``vmast serve``:
the storage card shows disk use per event and batch (the API's numbers), the job page shows
the job's, and deleting an event that jobs use asks first, naming those jobs and the bytes
freed; dismissing keeps everything, accepting removes the event and its jobs."""

from __future__ import annotations

import time

import httpx
import pytest

from tests.backend.factories import synthetic_dac_files
from tests.conftest import EXAMPLES
from tests.frontend.helpers import PageWatch
from tests.frontend.test_dashboard import screenshot, wait_js

pytestmark = pytest.mark.browser


def _prepare(base: str) -> dict:
    c = httpx.Client(base_url=base, timeout=60, headers={"X-VMAST-Client": "test"})
    files = [("files", (n, d, "application/octet-stream"))
             for n, d in synthetic_dac_files(name="hk_event", duration_s=8.0, fs_hz=256.0)]
    ev = c.post("/api/events", files=files).json()
    veh = c.post("/api/vehicles", content=(EXAMPLES / "pf24" / "vehicle.toml").read_bytes(),
                 headers={"Content-Type": "application/toml"}).json()
    b = c.post("/api/jobs", json={"kind": "drivefile", "event_ids": [ev["id"]],
                                  "vehicle_id": veh["id"]}).json()
    jid = b["jobs"][0]["id"]
    deadline = time.monotonic() + 120
    while c.get(f"/api/jobs/{jid}").json()["status"] != "succeeded":
        assert time.monotonic() < deadline, c.get(f"/api/jobs/{jid}").json()
        time.sleep(0.3)
    return {"client": c, "event": ev, "job": jid, "batch": b["batch_id"]}


def test_disk_use_and_confirmed_deletion(chromium, service, artifacts):
    base = service.url
    got = _prepare(base)
    c, ev, jid = got["client"], got["event"], got["job"]
    eu = c.get(f"/api/events/{ev['id']}/usage").json()
    ju = c.get(f"/api/jobs/{jid}/usage").json()

    ctx = chromium.new_context(viewport={"width": 1280, "height": 900})
    page = ctx.new_page()
    watch = PageWatch(page, base)
    # the job page: its disk use and a delete button
    page.goto(f"{base}/jobs/{jid}")
    page.wait_for_selector("#job-storage [data-bytes]", timeout=60_000)
    assert int(page.get_attribute("#job-storage [data-bytes]", "data-bytes")) == ju["bytes"]
    assert page.is_visible(f"#job-storage [data-delete-job='{jid}']")
    wait_js(page, "window.vmast && window.vmast.ready", 120, "the job page")
    screenshot(page, artifacts, "housekeeping-job-1280")

    page.goto(base + "/")
    wait_js(page, "window.vmast && window.vmast.ready", 60, "the start page")
    row = f"#storage-table tr[data-usage-event='{ev['id']}']"
    page.wait_for_selector(row, timeout=30_000)
    assert int(page.get_attribute(row, "data-bytes")) == eu["bytes"]
    summary = page.text_content("#storage-summary")
    assert "disk ok" in summary and "retention: off" in summary
    batch_row = f"#storage-table tr[data-usage-batch='{got['batch']}']"
    assert int(page.get_attribute(batch_row, "data-bytes")) == ju["bytes"]
    assert page.is_visible(f"#jobs-table [data-delete-job='{jid}']")
    for w in (1280, 1920):
        page.set_viewport_size({"width": w, "height": 900})
        page.evaluate("document.getElementById('storage').scrollIntoView()")
        screenshot(page, artifacts, f"housekeeping-start-{w}")
    # an upload made elsewhere (a colleague, the API) shows in the storage card by itself
    files = [("files", (n, d, "application/octet-stream"))
             for n, d in synthetic_dac_files(name="hk_other", duration_s=4.0, fs_hz=256.0,
                                             seed=3)]
    other = c.post("/api/events", files=files).json()
    page.wait_for_selector(f"#storage-table tr[data-usage-event='{other['id']}']",
                           timeout=30_000)
    st = c.get("/api/storage").json()
    wait_js(page, "document.getElementById('storage-summary').textContent.includes("
            f"'in {st['events']['files']} · disk')", 30, "the storage totals")

    # delete the event from the events table: a confirmation naming the job, dismissed
    messages: list[str] = []

    def dismiss(d):
        messages.append(d.message)
        d.dismiss()

    page.once("dialog", dismiss)
    page.click(f"#events-table tr[data-event-id='{ev['id']}'] button.danger")
    deadline = time.monotonic() + 10
    while not messages and time.monotonic() < deadline:
        page.wait_for_timeout(100)
    assert messages, "no confirmation was asked"
    text = messages[0]
    assert ev["name"] in text and f"#{jid}" in text and "deleted too" in text
    assert "cannot be undone" in text and "frees" in text
    assert c.get(f"/api/events/{ev['id']}").status_code == 200  # dismissed: nothing went
    assert c.get(f"/api/jobs/{jid}").status_code == 200

    # accepted: the event and its job go, the card follows
    page.once("dialog", lambda d: d.accept())
    page.click(f"#events-table tr[data-event-id='{ev['id']}'] button.danger")
    page.wait_for_selector("#events-status[data-kind=ok]", timeout=30_000)
    assert "and 1 job(s)" in page.text_content("#events-status")
    assert c.get(f"/api/events/{ev['id']}").status_code == 404
    assert c.get(f"/api/jobs/{jid}").status_code == 404
    wait_js(page, f"!document.querySelector(\"{row}\")", 30, "the event row to leave the card")
    assert not page.query_selector(f"#jobs-table tr[data-job-id='{jid}']")
    watch.assert_clean()
    ctx.close()
