"""The start page's job list at scale (issue 15): pages of 50 with a pager and counts, rows
kept live by the progress stream (no 250 ms polling), polling every ≥ 2 s only when the
stream is down."""

from __future__ import annotations

import sqlite3
import time
from datetime import UTC, datetime, timedelta

import pytest

from tests.frontend.conftest import Service


def _poll_until(page, js: str, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while True:
        v = page.evaluate(js)
        if v:
            return v
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


@pytest.fixture(scope="module")
def listed_service(tmp_path_factory):
    svc = Service(tmp_path_factory.mktemp("vmast-jobs-list") / "data", workers=0)
    try:
        svc.wait_ready(90)
        now = datetime.now(UTC).isoformat(sep=" ")
        # the running job's heartbeat lies ahead, so the server's reaper leaves it running
        later = (datetime.now(UTC) + timedelta(hours=1)).isoformat(sep=" ")
        con = sqlite3.connect(svc.data_dir / "vmast.db")
        con.execute("INSERT INTO batches (kind, options, created_at) VALUES ('full', '{}', ?)",
                    (now,))
        statuses = ["succeeded", "failed", "cancelled", "queued"]
        con.executemany(
            "INSERT INTO jobs (batch_id, kind, options, status, progress, message, attempts, "
            "created_at) VALUES (1, 'full', '{}', ?, ?, ?, 0, ?)",
            [(statuses[i % 4], 1.0 if i % 4 == 0 else 0.0, statuses[i % 4], now)
             for i in range(119)])
        con.execute("INSERT INTO jobs (batch_id, kind, options, status, progress, message, "
                    "attempts, created_at, started_at, heartbeat_at) VALUES "
                    "(1, 'full', '{}', 'running', 0.1, 'shaking', 1, ?, ?, ?)", (now, now, later))
        con.commit()
        con.close()
        yield svc
    finally:
        svc.stop()


def test_pages_counts_and_live_progress(chromium, listed_service, artifacts):
    svc = listed_service
    ctx = chromium.new_context(viewport={"width": 1280, "height": 900})
    page = ctx.new_page()
    pages: list[str] = []
    page.on("request", lambda r: pages.append(r.url) if "/api/jobs" in r.url else None)
    page.goto(svc.url + "/")
    _poll_until(page, "window.vmast && window.vmast.ready", 30, "the start page")
    _poll_until(page, "document.querySelectorAll('#jobs-table tbody tr[data-job-id]').length "
                      "=== 50", 10, "the first page of jobs")
    ids = page.evaluate("Array.from(document.querySelectorAll('#jobs-table tbody "
                        "tr[data-job-id]')).map(r => Number(r.dataset.jobId))")
    assert ids == list(range(120, 70, -1))
    pager = page.text_content("#jobs-pager")
    assert "Jobs 1–50 of 120" in pager, pager
    assert "running 1" in pager and "queued 29" in pager and "failed 30" in pager, pager
    page.screenshot(path=str(artifacts / "jobs-list-1280.png"), full_page=True)

    # live: the running job's progress is pushed, no page polling meanwhile
    _poll_until(page, "window.vmast.live && window.vmast.live.mode === 'sse'", 10, "the stream")
    n_before = sum("/api/jobs/page" in u for u in pages)
    con = sqlite3.connect(svc.data_dir / "vmast.db")
    t0 = time.monotonic()
    con.execute("UPDATE jobs SET progress = 0.63, message = 'shaking fast' WHERE id = 120")
    con.commit()
    _poll_until(page, "(document.querySelector('tr[data-job-id=\"120\"] .progress') || "
                      "{dataset: {}}).dataset.value === '63.0'", 5, "the pushed progress")
    pushed_s = time.monotonic() - t0
    assert pushed_s <= 1.5, pushed_s
    time.sleep(2.5)
    assert sum("/api/jobs/page" in u for u in pages) == n_before, "the page polled the list"
    assert not any(u.endswith("/api/jobs") or "/api/jobs?" in u for u in pages), pages

    # older pages; the last one has 20
    page.click("#jobs-older")
    _poll_until(page, "document.querySelector('#jobs-table tbody tr[data-job-id]') && "
                      "document.querySelector('#jobs-table tbody tr[data-job-id]')"
                      ".dataset.jobId === '70'", 10, "page 2")
    assert "Jobs 51–100 of 120" in page.text_content("#jobs-pager")
    page.click("#jobs-older")
    _poll_until(page, "document.querySelectorAll('#jobs-table tbody tr[data-job-id]').length "
                      "=== 20", 10, "page 3")
    assert page.is_disabled("#jobs-older")
    page.click("#jobs-first")
    _poll_until(page, "document.querySelector('#jobs-table tbody tr[data-job-id]')"
                      ".dataset.jobId === '120'", 10, "back to the newest")

    # a new job appears at the top by itself
    now = datetime.now(UTC).isoformat(sep=" ")
    con.execute("INSERT INTO jobs (batch_id, kind, options, status, progress, message, "
                "attempts, created_at) VALUES (1, 'full', '{}', 'queued', 0, 'queued', 0, ?)",
                (now,))
    con.commit()
    con.close()
    _poll_until(page, "document.querySelector('#jobs-table tbody tr[data-job-id]')"
                      ".dataset.jobId === '121'", 5, "the new job")
    _poll_until(page, "document.getElementById('jobs-pager').textContent.includes('of 121')",
                5, "the new count")
    page.set_viewport_size({"width": 1920, "height": 1000})
    page.screenshot(path=str(artifacts / "jobs-list-1920.png"), full_page=True)
    ctx.close()


def test_polling_fallback_when_the_stream_is_refused(chromium, listed_service):
    """With the stream unreachable the page reads the list every 2 s or more, not faster."""
    svc = listed_service
    ctx = chromium.new_context()
    page = ctx.new_page()
    page.route("**/api/jobs/stream*", lambda route: route.abort())
    times: list[float] = []
    page.on("request", lambda r: times.append(time.monotonic())
            if "/api/jobs/page" in r.url else None)
    page.goto(svc.url + "/")
    _poll_until(page, "window.vmast && window.vmast.ready", 30, "the start page")
    page.wait_for_timeout(7000)  # (not time.sleep: the route handler runs meanwhile)
    mode = page.evaluate("window.vmast.live.mode")
    ctx.close()
    assert mode == "polling"
    gaps = [b - a for a, b in zip(times[1:], times[2:], strict=False)]
    assert len(times) >= 3, times
    assert min(gaps) >= 1.9, gaps
