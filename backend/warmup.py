"""Warm the service's own code paths before the first request or job pays for them.

:func:`vmast.warmup.warm_up` loads the core's compiled kernels; what it leaves cold is the
service's side of an upload and of a job — imports (Blosc2 alone is ~0.15 s), the quality
check's kernels in the API process, SQLAlchemy's first compilation of the job table's
statements, pydantic's first validation of the job options — which the first upload
(≈ 1.2 s on a quiet machine, measured) and each worker's first job (≈ 0.6 s of CPU more
than the next) paid. The functions here run those paths once on a tiny synthetic event,
touching no stored data and no job:

* :func:`warm_api` — the upload path (DAC parse, quality checks, container encode and read)
  and, with ``settings``, the publishing Celery app (celery's import and the app, ≈ 0.25 s
  that the first job submission, or the reaper's first pass a few seconds after start, paid
  in the API process, holding the GIL under a request) and, with the app, plotly.min.js
  compressed for the pages (≈ 0.2 s that the first page visit waited for); ``vmast serve``
  runs it in a background thread while the workers start.
* :func:`warm_worker` — the job path (inputs, the pipeline with fatigue and rainflow plots,
  the summary's JSON, the container encode/read, the job table's statements on no row);
  ``vmast worker`` runs it after the kernel warm-up, before its first heartbeat.

Both are best-effort: a failure is logged and never keeps a process down (the real
request or job then reports the real error).
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from backend.settings import Settings

__all__ = ["warm_api", "warm_worker"]

log = logging.getLogger("vmast.warmup")


def _event(duration_s: float = 2.0):
    from vmast.synthetic import make_event

    return make_event(duration_s=duration_s, fs_hz=512.0, seed=0, ramp_s=0.25)


def _container_round_trip(channels) -> None:
    from backend.store.chunked import GroupReader, encode_group, header_bytes, header_hash

    blob, _ = encode_group([(c.name, c.units, c.data) for c in channels],
                           dt=channels[0].dt, t0=channels[0].t0)
    hb = header_bytes(blob)
    r = GroupReader(lambda start, length: blob[start:start + length], name="warm-up",
                    header_sha256=header_hash(hb), header_len=len(hb))
    r.read(0)
    r.envelope(0, max_points=64)


def warm_api(settings: Settings | None = None, app: Any = None) -> float:
    """Run the upload path once (no database, no stored file); with ``settings``, also build
    the Celery app that publishes the jobs (no connection, no message); with the FastAPI
    ``app``, first its pages' plotly.min.js (content tag and compressed copy). Returns its
    seconds."""
    t0 = time.perf_counter()
    if app is not None:
        try:
            app.state.warm_pages()          # (backend.app._add_pages)
        except Exception:  # noqa: BLE001 - best effort: the page's request reports the error
            log.exception("API warm-up of the pages failed")
    try:
        import backend.store  # noqa: F401  (and Blosc2 through the container module)
        from backend.services.event_checks import channel_quality
        from vmast.io.channel import Channel
        from vmast.io.dac import parse_dac  # noqa: F401

        ev = _event()
        chans = list(ev.event.channels)
        for c in chans[:1]:
            channel_quality([Channel(name=c.name, units=c.units, dt=c.dt, data=c.data,
                                     t0=c.t0)])
        _container_round_trip(chans)
    except Exception:  # noqa: BLE001 - best effort (see the module docstring)
        log.exception("API warm-up failed")
    if settings is not None:
        try:
            from backend.dispatch import celery_app

            celery_app(settings)
        except Exception:  # noqa: BLE001 - best effort: the first publish reports the error
            log.exception("API warm-up of the job queue failed")
    return time.perf_counter() - t0


def warm_worker(settings: Settings | None = None) -> float:
    """Run the job path once on a 2 s synthetic event; with ``settings``, also the job
    table's statements (on job id 0, which no row has). Returns its seconds."""
    t0 = time.perf_counter()
    from backend.services.jobs import claim_job

    try:
        from backend.services.pipeline import PipelineInputs, run_pipeline
        from backend.storage import json_bytes
        from vmast.config import dump_toml, load_powertrain
        from vmast.warmup import _POWERTRAIN

        ev = _event()
        out = run_pipeline(PipelineInputs(
            kind="full", event=ev.event, vehicle_toml=dump_toml(ev.vehicle),
            powertrain_toml=dump_toml(load_powertrain(_POWERTRAIN))))
        json_bytes(out.summary)
        _container_round_trip(list(out.groups["loads"].channels))
    except Exception:  # noqa: BLE001 - best effort (see the module docstring)
        log.exception("worker warm-up failed")
    if settings is not None:
        try:
            claim_job(settings, 0, worker_id="warm-up")   # no job 0: changes nothing
            _warm_reads(settings)
        except Exception as e:  # noqa: BLE001 - e.g. the tables are not created yet
            log.info("worker warm-up of the job table skipped: %s", e)
    return time.perf_counter() - t0


def _warm_reads(settings: Settings) -> None:
    from sqlalchemy import select

    from backend.db import session_factory
    from backend.models import Event, Job, Result, Setup

    with session_factory(settings)() as s:
        s.get(Job, 0)
        s.get(Setup, 0)
        s.get(Event, 0)
        s.scalar(select(Result).where(Result.job_id == 0, Result.group == "drive"))
