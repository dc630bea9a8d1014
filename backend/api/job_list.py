"""The job list for 100 000 jobs: keyset pages with filters and counts, and progress pushed
as Server-Sent Events.

``GET /api/jobs/page`` — newest first, ``limit`` slim rows older than ``cursor``, filters
``batch_id``, ``status`` (comma separated), ``event_id``, ``powertrain_id`` (the design),
``kind``; ``counts=true`` adds the number of jobs per status under the other filters.

``GET /api/jobs/stream`` — ``text/event-stream``: ``event: job`` with a slim row whenever
a job's status, progress or message changes (all jobs, one ``batch_id`` or one
``job_id``), ``event: counts`` when the counts per status change, a comment every 15 s to
keep proxies from closing an idle stream. The server looks for changes every
``settings.sse_poll_s`` (0.25 s: a worker writes progress at most every 0.25 s), so a
change reaches the page within about half a second. Clients that cannot hold a stream fall
back to reading ``/api/jobs/page`` every 2 s or more.
"""

from __future__ import annotations

import asyncio
import json
import time
from datetime import timedelta
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse, StreamingResponse
from starlette.concurrency import run_in_threadpool

from backend.api.deps import SessionDep, SettingsDep
from backend.db import session_factory
from backend.models import utcnow
from backend.services.job_list import (
    MAX_PAGE,
    JobFilter,
    job_changes,
    job_counts,
    job_page,
    max_job_id,
)
from backend.settings import Settings
from backend.validation import IdQuery

router = APIRouter(prefix="/api", tags=["jobs"])

#: a comment line this often keeps an idle stream open through proxies [s]
KEEPALIVE_S = 15.0
#: how often the counts per status are recomputed for a stream [s]
COUNTS_EVERY_S = 1.0


@router.get("/jobs/page", summary="A page of jobs (newest first, keyset cursor), with filters "
            "and counts per status")
def jobs_page(s: SessionDep,
              cursor: Annotated[IdQuery | None, Query(
                  description="next_cursor of the previous page")] = None,
              limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = 50,
              batch_id: IdQuery | None = None,
              status: Annotated[str | None, Query(
                  description="one status or several, comma separated")] = None,
              event_id: IdQuery | None = None,
              powertrain_id: Annotated[IdQuery | None, Query(
                  description="the design (powertrain setup)")] = None,
              kind: str | None = None,
              counts: bool = False) -> JSONResponse:
    flt = JobFilter.parse(status=status, kind=kind, batch_id=batch_id, event_id=event_id,
                          powertrain_id=powertrain_id)
    out = job_page(s, flt, limit=limit, cursor=cursor)
    if counts:
        out["counts"] = job_counts(s, flt)
    return JSONResponse(out)  # plain JSON values already: no response-model pass


def _sse(event: str, data: Any) -> bytes:
    return f"event: {event}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n".encode()


class _Watcher:
    """What one stream has sent, to push only changes."""

    def __init__(self, settings: Settings, flt: JobFilter) -> None:
        self.settings = settings
        self.flt = flt
        self.sent: dict[int, tuple] = {}
        self.watch: set[int] = set()
        self.above_id = 0
        self.since = utcnow()
        self.counts: dict[str, int] | None = None

    def start(self) -> None:
        with session_factory(self.settings)() as s:
            self.above_id = max_job_id(s) if self.flt.job_id is None else 0
            self.since = utcnow() - timedelta(seconds=1)

    def poll(self, with_counts: bool) -> list[bytes]:
        now = utcnow()
        out: list[bytes] = []
        with session_factory(self.settings)() as s:
            rows = job_changes(s, self.flt, since=self.since, above_id=self.above_id,
                               watch=self.watch)
            counts = job_counts(s, self.flt, max_age_s=COUNTS_EVERY_S / 2) \
                if with_counts else None
        # overlap the windows by a second: a row committed with a slightly older
        # finished_at is not missed; ``sent`` keeps duplicates out
        self.since = now - timedelta(seconds=1)
        for r in rows:
            key = (r["status"], r["progress"], r["message"])
            self.above_id = max(self.above_id, r["id"])
            if r["status"] in ("running", "queued"):
                self.watch.add(r["id"])
            else:
                self.watch.discard(r["id"])
            if self.sent.get(r["id"]) != key:
                self.sent[r["id"]] = key
                out.append(_sse("job", r))
        if len(self.sent) > 20_000:  # a long-lived stream forgets finished jobs
            self.sent = {k: v for k, v in self.sent.items() if k in self.watch}
        if counts is not None and counts != self.counts:
            self.counts = counts
            out.append(_sse("counts", counts))
        return out


@router.get("/jobs/stream", summary="Job progress pushed as Server-Sent Events",
            response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}}})
async def jobs_stream(request: Request, settings: SettingsDep,
                      batch_id: IdQuery | None = None,
                      job_id: IdQuery | None = None) -> StreamingResponse:
    flt = JobFilter(batch_id=batch_id, job_id=job_id)
    w = _Watcher(settings, flt)
    await run_in_threadpool(w.start)

    async def events():
        yield b"retry: 2000\n\n"
        last_counts = last_ping = time.monotonic() - COUNTS_EVERY_S
        while True:
            if await request.is_disconnected():
                return
            now = time.monotonic()
            with_counts = job_id is None and now - last_counts >= COUNTS_EVERY_S
            if with_counts:
                last_counts = now
            try:
                chunks = await run_in_threadpool(w.poll, with_counts)
            except Exception as e:  # noqa: BLE001 - a database hiccup: say so, keep going
                chunks = [_sse("error", {"detail": f"{type(e).__name__}: {e}"})]
            for c in chunks:
                yield c
            if not chunks and now - last_ping >= KEEPALIVE_S:
                last_ping = now
                yield b": keep-alive\n\n"
            elif chunks:
                last_ping = now
            await asyncio.sleep(settings.sse_poll_s)

    return StreamingResponse(events(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
