"""The job list at scale (issue 15): keyset pages with filters and counts, and progress
pushed as Server-Sent Events — against SQLite and PostgreSQL."""

from __future__ import annotations

import json
import socket
import threading
import time

import pytest


@pytest.fixture
def many_jobs(settings, client):
    """1 234 jobs in 3 batches over 2 events and 2 designs, with mixed statuses (inserted
    directly: the list does not care how they were made)."""
    from backend.db import session_scope
    from backend.models import Batch, Event, Job, Setup
    from backend.services.job_list import clear_counts_cache

    clear_counts_cache()  # PostgreSQL tests reuse one database (and its URL)
    statuses = ["succeeded", "failed", "queued", "running", "cancelled"]
    with session_scope(settings) as s:
        evs = [Event(name=f"lap_{i}", kind="dac", n_samples=1, rate_hz=1, duration_s=1,
                     array_path="x", content_hash="h") for i in range(2)]
        pts = [Setup(kind="powertrain", name=f"mounts {c}", toml="", content_hash="h")
               for c in "AB"]
        batches = [Batch(kind="full") for _ in range(3)]
        s.add_all([*evs, *pts, *batches])
        s.flush()
        for i in range(1234):
            s.add(Job(kind="full", batch_id=batches[i % 3].id, event_id=evs[i % 2].id,
                      powertrain_id=pts[(i // 2) % 2].id, status=statuses[i % 5],
                      progress=0.5, message="m" * (i % 3)))
        s.flush()
        ids = {"events": [e.id for e in evs], "powertrains": [p.id for p in pts],
               "batches": [b.id for b in batches]}
    return ids


def _all_pages(client, **params):
    items, cursor, pages = [], None, 0
    while True:
        q = dict(params, **({"cursor": cursor} if cursor else {}))
        r = client.get("/api/jobs/page", params=q)
        assert r.status_code == 200, r.text
        d = r.json()
        items += d["items"]
        pages += 1
        cursor = d["next_cursor"]
        if cursor is None:
            return items, pages


def test_keyset_pages_cover_every_job_once(client, many_jobs):
    items, pages = _all_pages(client, limit=100)
    ids = [j["id"] for j in items]
    assert len(ids) == 1234 == len(set(ids)) and pages == 13
    assert ids == sorted(ids, reverse=True)
    j = items[0]
    assert set(j) >= {"id", "status", "progress", "event_name", "powertrain_name", "batch_id"}
    assert "options" not in j and "results" not in j  # slim
    assert j["powertrain_name"].startswith("mounts ") and j["event_name"].startswith("lap_")


def test_filters_and_counts(client, many_jobs):
    b = many_jobs["batches"][1]
    ev = many_jobs["events"][0]
    pt = many_jobs["powertrains"][1]
    for params, pred in (({"batch_id": b}, lambda j: j["batch_id"] == b),
                         ({"status": "failed,running"}, lambda j: j["status"] in
                          ("failed", "running")),
                         ({"event_id": ev}, lambda j: j["event_id"] == ev),
                         ({"powertrain_id": pt}, lambda j: j["powertrain_id"] == pt),
                         ({"batch_id": b, "status": "queued", "event_id": ev},
                          lambda j: j["batch_id"] == b and j["status"] == "queued"
                          and j["event_id"] == ev)):
        items, _ = _all_pages(client, limit=97, **params)
        every, _ = _all_pages(client, limit=500)
        assert [j["id"] for j in items] == [j["id"] for j in every if pred(j)], params
    r = client.get("/api/jobs/page", params={"batch_id": b, "counts": "true", "limit": 1})
    counts = r.json()["counts"]
    every, _ = _all_pages(client, limit=500)
    mine = [j for j in every if j["batch_id"] == b]
    assert counts["total"] == len(mine)
    for st in ("succeeded", "failed", "queued", "running", "cancelled"):
        assert counts[st] == sum(j["status"] == st for j in mine)


def test_bad_page_parameters_are_422(client):
    for params, field in (({"status": "done"}, "status"), ({"limit": 0}, "limit"),
                          ({"limit": 501}, "limit"), ({"cursor": 2**40}, "cursor"),
                          ({"kind": "x"}, "kind"), ({"batch_id": -1}, "batch_id")):
        r = client.get("/api/jobs/page", params=params)
        assert r.status_code == 422, (params, r.text)
        assert field in r.json()["detail"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def live_server(settings):
    """The app under a real uvicorn (an SSE stream needs a real server)."""
    import uvicorn

    from backend.app import create_app

    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(create_app(settings), host="127.0.0.1", port=port,
                                           log_level="error"))
    th = threading.Thread(target=server.run, daemon=True)
    th.start()
    for _ in range(200):
        if server.started:
            break
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    server.should_exit = True
    th.join(10)


class _Events:
    """Read an SSE stream in a thread; ``wait(pred)`` → (event, data, seconds waited)."""

    def __init__(self, url: str) -> None:
        import httpx

        self.got: list[tuple[float, str, dict]] = []
        self.cond = threading.Condition()
        self._client = httpx.Client(timeout=None)
        self._stop = False
        self.status: int | None = None
        self.ctype = ""

        def run() -> None:
            try:
                with self._client.stream("GET", url) as r:
                    self.status, self.ctype = r.status_code, r.headers.get("content-type", "")
                    event, data = "message", ""
                    for line in r.iter_lines():
                        if self._stop:
                            return
                        if line.startswith("event: "):
                            event = line[7:]
                        elif line.startswith("data: "):
                            data = line[6:]
                        elif line == "" and data:
                            with self.cond:
                                self.got.append((time.monotonic(), event, json.loads(data)))
                                self.cond.notify_all()
                            event, data = "message", ""
            except httpx.HTTPError:
                # close() shuts the connection under a blocked read: that read's error is
                # the end of the stream; any other is the test's business
                if not self._stop:
                    raise

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def wait(self, pred, timeout: float = 5.0, since: float | None = None
             ) -> tuple[str, dict, float]:
        """The first event at or after ``since`` (default: now) matching ``pred``, and its
        delay after ``since`` [s]."""
        t0 = time.monotonic() if since is None else since
        with self.cond:
            while True:
                for t, ev, d in self.got:
                    if t >= t0 - 0.001 and pred(ev, d):
                        return ev, d, t - t0
                left = timeout - (time.monotonic() - t0)
                assert left > 0, f"no such event within {timeout} s; got {self.got[-5:]}"
                self.cond.wait(left)

    def close(self) -> None:
        self._stop = True
        self._client.close()
        self.thread.join(5)


def test_progress_is_pushed_by_sse(settings, live_server, many_jobs):
    from sqlalchemy import update

    from backend.db import session_scope
    from backend.models import Job, utcnow

    with session_scope(settings) as s:
        jid = s.scalars(Job.__table__.select().with_only_columns(Job.id)
                        .where(Job.status == "running").limit(1)).first()
        other = s.scalars(Job.__table__.select().with_only_columns(Job.id)
                          .where(Job.status == "queued").limit(1)).first()
    batch = many_jobs["batches"][0]
    all_jobs = _Events(f"{live_server}/api/jobs/stream")
    one = _Events(f"{live_server}/api/jobs/stream?job_id={jid}")
    try:
        time.sleep(1.0)
        assert all_jobs.status == 200 and all_jobs.ctype.startswith("text/event-stream")
        lat = []
        for k in range(5):
            t_change = time.monotonic()
            with session_scope(settings) as s:
                s.execute(update(Job).where(Job.id == jid)
                          .values(progress=0.6 + 0.05 * k, message=f"step {k}"))
            for stream in (all_jobs, one):
                ev, d, dt = stream.wait(lambda e, d, k=k: e == "job" and d["id"] == jid
                                        and d["message"] == f"step {k}", since=t_change)
                assert d["progress"] == pytest.approx(0.6 + 0.05 * k)
                lat.append(dt)
        assert max(lat) <= 1.0, lat
        # a queued job that starts, and one that finishes, are pushed too
        t = time.monotonic()
        with session_scope(settings) as s:
            s.execute(update(Job).where(Job.id == other).values(status="running"))
        all_jobs.wait(lambda e, d: e == "job" and d["id"] == other and d["status"] == "running",
                      since=t)
        t = time.monotonic()
        with session_scope(settings) as s:
            s.execute(update(Job).where(Job.id == jid).values(status="succeeded", progress=1.0,
                                                              finished_at=utcnow()))
        one.wait(lambda e, d: e == "job" and d["id"] == jid and d["status"] == "succeeded",
                 since=t)
        # a new job, and the counts
        t = time.monotonic()
        with session_scope(settings) as s:
            s.add(Job(kind="full", batch_id=batch, status="queued"))
        all_jobs.wait(lambda e, d: e == "job" and d["status"] == "queued"
                      and d["batch_id"] == batch, since=t)
        all_jobs.wait(lambda e, d: e == "counts" and d["total"] == 1235, since=t)
        # the job stream pushes nothing about other jobs
        assert all(d["id"] == jid for _, e, d in one.got if e == "job")
    finally:
        all_jobs.close()
        one.close()


def test_full_list_results_per_row(settings, client):
    """``GET /api/jobs`` keeps each stored row's entry by its container's content hash; a
    derived row (no container, hash "") is read every time, so two jobs' derived groups of
    different lengths each show their own ``n``, and a row added later shows up."""
    from backend.db import session_scope
    from backend.models import Event, Job, Result

    with session_scope(settings) as s:
        ev = Event(name="lap", kind="dac", n_samples=1, rate_hz=1, duration_s=1,
                   array_path="x", content_hash="h")
        s.add(ev)
        s.flush()
        jobs = [Job(kind="full", event_id=ev.id, status="succeeded") for _ in range(2)]
        s.add_all(jobs)
        s.flush()
        for k, j in enumerate(jobs):
            chans = [{"name": "A_x", "units": "mm"}]
            s.add_all([
                Result(job_id=j.id, group="euler", format="derived", path="", content_hash="",
                       meta={"channels": chans, "dt": 1 / 512, "n": 100 * (k + 1)}),
                Result(job_id=j.id, group="loads", format="vcg", path="r/x.vcg",
                       content_hash="ab" * 32, meta={"channels": chans, "dt": 0.5, "n": 7}),
                Result(job_id=j.id, group="summary", format="json", path="r/s.json",
                       content_hash="cd" * 32, meta={"bytes": 3})])
        ids = [j.id for j in jobs]

    def listed():
        return {j["id"]: j["results"] for j in client.get("/api/jobs").json()}

    for _ in range(2):  # the second read takes the loads entries from the process's cache
        got = listed()
        for k, jid in enumerate(ids):
            assert got[jid] == client.get(f"/api/jobs/{jid}").json()["results"]
            assert [(r["group"], r["n"]) for r in got[jid]] == [("euler", 100 * (k + 1)),
                                                               ("loads", 7)]
    with session_scope(settings) as s:
        s.add(Result(job_id=ids[0], group="motion", format="derived", path="",
                     content_hash="", meta={"channels": [], "dt": 0.1, "n": 3}))
    assert [r["group"] for r in listed()[ids[0]]] == ["euler", "loads", "motion"]
