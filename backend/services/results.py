"""Reading job results: JSON views, channel data, downloads and the design comparison."""

from __future__ import annotations

import io
import math
import tempfile
import threading
import zipfile
from collections import OrderedDict
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Event, Job, Result, Setup, as_utc, utcnow
from backend.services.jobs import load_event_channelset, load_result_group, load_summary
from backend.services.pipeline import FatigueOptions, fatigue_settings
from backend.settings import Settings
from backend.storage import jsonable
from vmast.errors import InputError
from vmast.io.channel import ChannelSet

__all__ = ["preload_inputs", "preload_results", "job_dict", "job_result", "result_row",
           "download", "compare", "DOWNLOAD_WHAT", "DOWNLOAD_FORMATS", "NotReady"]

DOWNLOAD_WHAT = ("drive", "loads", "motion")
DOWNLOAD_FORMATS = ("rsp", "mat", "csv", "dac")


class NotReady(InputError):
    """A result asked for before the job succeeded."""


def _input_names(job: Job, names: dict[tuple[str, int], str] | None = None
                 ) -> dict[str, str | None]:
    """``event_name``, ``vehicle_name``, ``powertrain_name`` (so pages never show "#2" where
    a name exists); None when the row is gone or the job has none. ``names``: from
    :func:`preload_inputs` (no lookups then)."""
    from sqlalchemy.orm import object_session

    s = object_session(job) if names is None else None
    out: dict[str, str | None] = {}
    for key, model, ident in (("event_name", Event, job.event_id),
                              ("vehicle_name", Setup, job.vehicle_id),
                              ("powertrain_name", Setup, job.powertrain_id)):
        if names is not None:
            out[key] = names.get((model.__tablename__, ident)) if ident is not None else None
            continue
        row = s.get(model, ident) if (s is not None and ident is not None) else None
        out[key] = row.name if row is not None else None
    return out


def preload_inputs(s: Session, jobs: list[Job]) -> dict[tuple[str, int], str]:
    """The names of the events and setups ``jobs`` refer to, in two queries (not three
    lookups per job), for :func:`job_dict`'s ``names``."""
    ev_ids = {j.event_id for j in jobs if j.event_id is not None}
    setup_ids = {i for j in jobs for i in (j.vehicle_id, j.powertrain_id) if i is not None}
    names: dict[tuple[str, int], str] = {}
    if ev_ids:
        names.update(((Event.__tablename__, i), n) for i, n in
                     s.execute(select(Event.id, Event.name).where(Event.id.in_(ev_ids))))
    if setup_ids:
        names.update(((Setup.__tablename__, i), n) for i, n in
                     s.execute(select(Setup.id, Setup.name).where(Setup.id.in_(setup_ids))))
    return names


#: (content hash, group, format) → a result row's entry in ``job_dict``'s ``results``: a row's
#: channels, dt and n are those of its container's header, which its content hash names, so
#: the entry of a hash is the same in every database and at every re-run; a poll of a batch
#: decodes each row's JSON meta once per process, not at every poll (on a batch of 15 finished
#: ``full`` jobs those decodes and the ORM rows were 60 % of ``GET /api/jobs``)
_RESULT_ENTRIES: OrderedDict[tuple[str, str, str], dict[str, Any]] = OrderedDict()
_RESULT_ENTRIES_LOCK = threading.Lock()
_RESULT_ENTRIES_MAX = 50_000
_IN_CHUNK = 500


def _result_entry(group: str, fmt: str, meta: dict[str, Any] | None) -> dict[str, Any]:
    meta = meta or {}
    return {"group": group, "format": fmt, "channels": meta.get("channels", []),
            "dt": meta.get("dt"), "n": meta.get("n")}


def preload_results(s: Session, jobs: list[Job]) -> dict[int, list[dict[str, Any]]]:
    """``job_dict``'s ``results`` of ``jobs`` (job id → entries in id order), from one query
    of the rows' keys and, for keys this process has not seen yet, one of their metadata."""
    ids = [j.id for j in jobs]
    rows: list[tuple[int, int, tuple[str, str, str]]] = []
    for i in range(0, len(ids), _IN_CHUNK):
        rows.extend((rid, jid, (h, group, fmt)) for rid, jid, h, group, fmt in s.execute(
            select(Result.id, Result.job_id, Result.content_hash, Result.group, Result.format)
            .where(Result.job_id.in_(ids[i:i + _IN_CHUNK]), Result.group != "summary")))
    with _RESULT_ENTRIES_LOCK:
        known = {key: _RESULT_ENTRIES[key] for _, _, key in rows if key in _RESULT_ENTRIES}
    # a derived row (recomputed on read) has no container, so no content hash to name its
    # entry by: it never enters the cache, and its meta is read at every call, by row id
    missing = [rid for rid, _, key in rows if key not in known]
    fresh: dict[tuple[str, str, str], dict[str, Any]] = {}
    by_id: dict[int, dict[str, Any]] = {}
    for i in range(0, len(missing), _IN_CHUNK):
        for rid, h, group, fmt, meta in s.execute(
                select(Result.id, Result.content_hash, Result.group, Result.format, Result.meta)
                .where(Result.id.in_(missing[i:i + _IN_CHUNK]))):
            entry = _result_entry(group, fmt, meta)
            by_id[rid] = entry
            if h:
                fresh[(h, group, fmt)] = entry
    if fresh:
        with _RESULT_ENTRIES_LOCK:
            _RESULT_ENTRIES.update(fresh)
            while len(_RESULT_ENTRIES) > _RESULT_ENTRIES_MAX:
                _RESULT_ENTRIES.popitem(last=False)
    out: dict[int, list[dict[str, Any]]] = {i: [] for i in ids}
    for rid, jid, key in sorted(rows):
        entry = known.get(key) or by_id.get(rid)   # (None: deleted between the two queries)
        if entry is not None:
            out[jid].append(entry)
    return out


def job_dict(job: Job, names: dict[tuple[str, int], str] | None = None,
             results: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """A job as the API shows it. ``names``: from :func:`preload_inputs`; ``results``: its
    entry of :func:`preload_results` (else read from ``job.results``)."""
    started, finished = as_utc(job.started_at), as_utc(job.finished_at)
    elapsed = None
    if started is not None:
        elapsed = ((finished or utcnow()) - started).total_seconds()
    return {
        "id": job.id, "batch_id": job.batch_id, "kind": job.kind, "event_id": job.event_id,
        "vehicle_id": job.vehicle_id, "powertrain_id": job.powertrain_id,
        "params_id": job.params_id, "source_job_id": job.source_job_id, "options": job.options,
        "status": job.status, "progress": job.progress, "message": job.message,
        "attempts": job.attempts, "worker_id": job.worker_id,
        "heartbeat_at": as_utc(job.heartbeat_at), "created_at": as_utc(job.created_at),
        "started_at": started, "finished_at": finished, "elapsed_s": elapsed,
        "error": job.error, **_input_names(job, names),
        "results": (results if results is not None else
                    [_result_entry(r.group, r.format, r.meta)
                     for r in job.results if r.group != "summary"]),
    }


def result_row(s: Session, job: Job, group: str) -> Result:
    if job.status == "corrupt":
        raise NotReady(f"job {job.id} is corrupt: {job.error}")
    if job.status != "succeeded":
        raise NotReady(f"job {job.id} is {job.status}: no results yet")
    row = s.scalar(select(Result).where(Result.job_id == job.id, Result.group == group))
    if row is None:
        have = ", ".join(r.group for r in job.results if r.group != "summary")
        raise LookupError(f"job {job.id} has no result group {group!r} (have: {have})")
    return row


def job_result(settings: Settings, s: Session, job: Job) -> dict[str, Any]:
    """The drive-file report, shaking summary, modes and fatigue table of a job."""
    row = result_row(s, job, "summary")
    return {"job_id": job.id, "kind": job.kind, **load_summary(settings, row)}


def download(settings: Settings, s: Session, job: Job, what: str, fmt: str
             ) -> tuple[bytes, str, str]:
    """A result group as a file: (content, media type, file name)."""
    if what not in DOWNLOAD_WHAT:
        raise InputError(f"what = {what!r}: choose one of {', '.join(DOWNLOAD_WHAT)}")
    if fmt not in DOWNLOAD_FORMATS:
        raise InputError(f"format = {fmt!r}: choose one of {', '.join(DOWNLOAD_FORMATS)}")
    row = result_row(s, job, what)
    from backend.store import lease

    with lease(settings, [row.path]):  # deletion leaves it alone while it is read
        cs = load_result_group(settings, row, s)
    base = f"job{job.id}_{what}"
    if fmt == "rsp":
        from vmast.io.rpc3 import rpc3_bytes

        return rpc3_bytes(cs), "application/octet-stream", f"{base}.rsp"
    if fmt == "dac":
        from vmast.io.dac import dac_bytes

        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for c in cs.channels:
                z.writestr(f"{base}_{c.name}.dac", dac_bytes(c))
        return buf.getvalue(), "application/zip", f"{base}_dac.zip"
    import vmast.io as vio

    writer = getattr(vio, f"write_{fmt}", None)
    if writer is None:  # the I/O layer writes these formats (vmast.io.write_mat / write_csv)
        raise InputError(f"format = {fmt!r} is not supported by this version of vmast.io")
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / f"{base}.{fmt}"
        writer(p, cs)
        data = p.read_bytes()
    media = "text/csv" if fmt == "csv" else "application/octet-stream"
    return data, media, p.name


def _ratio(x: float | None, base: float | None) -> float | None:
    if x is None or base is None or not math.isfinite(x) or not math.isfinite(base) or base == 0:
        return None
    return x / base


def _label(s: Session, job: Job) -> dict[str, Any]:
    ev = s.get(Event, job.event_id) if job.event_id else None
    pt = s.get(Setup, job.powertrain_id) if job.powertrain_id else None
    return {"job_id": job.id, "kind": job.kind, "event_id": job.event_id,
            "event": ev.name if ev else None, "powertrain_id": job.powertrain_id,
            "powertrain": f"{pt.name} v{pt.version}" if pt else None,
            "label": " / ".join(x for x in (ev.name if ev else None,
                                             f"{pt.name} v{pt.version}" if pt else None) if x)
            or f"job {job.id}"}


def compare(settings: Settings, s: Session, job_ids: list[int],
            fatigue: FatigueOptions | None = None) -> dict[str, Any]:
    """Per mount-force channel and job: pseudo-damage, RMS, max, min and ratios to the first job.

    ``fatigue`` defaults to the first job's fatigue options; every job is evaluated with the
    same settings, so the ratios compare like with like. Where a job's options map simulated
    channels to measured event channels (``measured_loads``), simulation-vs-test numbers follow.
    """
    from vmast.fatigue import correlate, fatigue_table

    if not job_ids:
        raise InputError("job_ids: give at least one job id")
    jobs: list[Job] = []
    for jid in job_ids:
        job = s.get(Job, jid)
        if job is None:
            raise LookupError(f"job {jid} does not exist")
        if job.status != "succeeded":
            raise NotReady(f"job {jid} is {job.status}: it has no loads to compare")
        jobs.append(job)
    first_opts = (jobs[0].options or {}).get("fatigue") or {}
    fo = fatigue or FatigueOptions.model_validate(first_opts)
    fs = fatigue_settings(fo)
    channels: dict[str, dict[str, Any]] = {}
    sim_vs_test: list[dict[str, Any]] = []
    for job in jobs:
        loads = load_result_group(settings, result_row(s, job, "loads"), s)
        forces = ChannelSet([c for c in loads.channels if c.name.startswith("F_")] or
                            loads.channels, name=loads.name)
        for row in fatigue_table(forces, fs):
            ch = channels.setdefault(row["channel"], {"channel": row["channel"],
                                                      "units": row.get("units", ""), "jobs": []})
            ch["jobs"].append({"job_id": job.id, **{k: row.get(k) for k in
                               ("pseudo_damage", "rms", "max", "min", "cycles", "max_range")}})
        mapping = (job.options or {}).get("measured_loads") or {}
        if mapping and job.event_id is not None:
            ev = s.get(Event, job.event_id)
            if ev is not None:
                ecs = load_event_channelset(settings, s, ev)
                for sim, test in mapping.items():
                    if sim in loads and test in ecs:
                        c = correlate(loads[sim], ecs[test], fs)
                        # the numbers only (PSD and histogram overlays are in /result)
                        scalars = {k: v for k, v in c.items()
                                   if k not in ("psd", "histogram")}
                        sim_vs_test.append({**scalars, "job_id": job.id, "sim_channel": sim,
                                            "test_channel": test})
    base_id = jobs[0].id
    for ch in channels.values():
        base = next((r for r in ch["jobs"] if r["job_id"] == base_id), None)
        for r in ch["jobs"]:
            r["ratio"] = {k: _ratio(r.get(k), base.get(k) if base else None)
                          for k in ("pseudo_damage", "rms", "max", "min")}
    return jsonable({
        "baseline_job_id": base_id, "settings": fo.model_dump(),
        "jobs": [_label(s, j) for j in jobs],
        "channels": list(channels.values()),
        "sim_vs_test": sim_vs_test,
    })
