"""Stored job results and event arrays: what is written, how it is read back, and checks.

What a job stores (``docs/operations.md``, "Storage layout"):

* ``drive`` and ``loads`` — bit-exact float64, as chunked, compressed containers with a
  min/max pyramid per channel (``.vcg``).
* what those inputs determine exactly is *not* stored but recomputed on demand (bit-exact:
  the same deterministic code on the same bit-exact inputs) and kept in a small in-process
  cache: the drive-file plot arrays (``accel_measured``, ``accel_rigid``,
  ``accel_reproduced``, ``euler``, ``flex``, ``relative``, ``locations``; from the event,
  vehicle and parameters) and the powertrain ``motion`` (from the drive and the
  powertrain); a shaking job's drive taken from the event is the event's.
* the summary (drive-file report, shaking summary, modes, fatigue) as JSON.

Every read checks the recorded SHA-256 (the whole object, or the container header and
each segment read). A job whose own result fails the check is marked ``corrupt`` with the
reason and is never served again; a damaged event names the event in the error.
"""

from __future__ import annotations

import json
import logging
import threading
from collections import OrderedDict
from typing import Any

import numpy as np
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.db import session_scope
from backend.models import Event, Job, Result
from backend.settings import Settings
from backend.store import CorruptData, open_group, read_verified, write_group
from vmast.io.channel import Channel, ChannelSet

__all__ = ["store_groups", "load_group", "load_summary", "load_event", "channel_envelope",
           "event_channel_envelope", "mark_corrupt", "DERIVED_GROUPS", "FLOAT32_GROUPS",
           "result_keys", "event_keys", "STORE_META_KEY"]

log = logging.getLogger(__name__)

#: drive-file plot arrays: recomputed from the event, vehicle and parameters on demand
DRIVEFILE_GROUPS = ("accel_measured", "accel_rigid", "accel_reproduced", "accel_residual",
                    "euler", "flex", "relative", "locations")
#: shaking outputs recomputed from the drive and the powertrain on demand
SHAKE_GROUPS = ("motion",)
DERIVED_GROUPS = DRIVEFILE_GROUPS + SHAKE_GROUPS
#: stored as float32 (plot-only data; everything else is float64, bit-exact)
FLOAT32_GROUPS: tuple[str, ...] = ()
#: key in ``EventChannel.meta`` of channel 0 holding the container's header hash
STORE_META_KEY = "_store"


# -- writing ----------------------------------------------------------------------------
def store_groups(settings: Settings, groups: dict[str, ChannelSet], summary: bytes, *,
                 drive_from_event: bool, written: list[str], kind: str = ""
                 ) -> list[dict[str, Any]]:
    """Store a job's outputs; return the rows' values. Keys written are appended to
    ``written`` (so that a failure can remove them)."""
    from backend.store import put_content

    rows = []
    for group, cs in groups.items():
        chans = cs.channels
        meta0 = {"channels": [{"name": c.name, "units": c.units} for c in chans],
                 "dt": float(chans[0].dt) if chans else None,
                 "t0": float(chans[0].t0) if chans else 0.0,
                 "n": int(chans[0].n) if chans else 0}
        stored_motion = group in SHAKE_GROUPS and settings.store_motion
        src = _derived_source(group, kind, drive_from_event=drive_from_event,
                              store_motion=settings.store_motion)
        if src is not None:
            rows.append({"group": group, "format": "derived", "path": "", "content_hash": "",
                         "meta": {**meta0, "source": src}})
            continue
        dtype = "<f4" if group in FLOAT32_GROUPS or stored_motion else "<f8"
        key, h, meta = write_group(settings, "results", [(c.name, c.units, c.data) for c in chans],
                                   dt=meta0["dt"] or 1.0, t0=meta0["t0"],
                                   dtypes=[dtype] * len(chans))
        written.append(key)
        rows.append({"group": group, "format": "vcg", "path": key, "content_hash": h,
                     "meta": meta})
    key, h = put_content(settings, "results", summary, ".json")
    written.append(key)
    rows.append({"group": "summary", "format": "json", "path": key, "content_hash": h,
                 "meta": {"bytes": len(summary)}})
    return rows


def _derived_source(group: str, kind: str, *, drive_from_event: bool,
                    store_motion: bool) -> str | None:
    """What recomputes ``group`` (None: it is stored). Every drive-file plot array is
    derived, also ones added to the core later."""
    if group == "drive":
        return "event" if drive_from_event else None
    if group == "loads":
        return None
    if group in SHAKE_GROUPS:
        return None if store_motion else "shake"
    if group in DRIVEFILE_GROUPS or kind in ("drivefile", "full"):
        return "drivefile"
    return None


# -- integrity ----------------------------------------------------------------------------
def mark_corrupt(settings: Settings, job_id: int, message: str) -> None:
    """Mark a job ``corrupt`` (its stored results failed their check)."""
    from backend.models import utcnow

    log.error("job %s: %s", job_id, message)
    try:
        with session_scope(settings) as s:
            s.execute(update(Job).where(Job.id == job_id, Job.status == "succeeded")
                      .values(status="corrupt", error=message, message="corrupt",
                              finished_at=Job.finished_at, heartbeat_at=utcnow())
                      .execution_options(synchronize_session=False))
    except Exception:  # noqa: BLE001 - the caller still reports the corruption
        log.exception("could not mark job %s corrupt", job_id)


def _job_check(settings: Settings, row: Result, fn):
    try:
        return fn()
    except CorruptData as e:
        msg = (f"job {row.job_id} result {row.group!r} is corrupt: {e}; the job is marked "
               "corrupt and its results are not served (re-run it)")
        mark_corrupt(settings, row.job_id, msg)
        raise CorruptData(msg) from None


# -- reading --------------------------------------------------------------------------------
def load_summary(settings: Settings, row: Result) -> dict[str, Any]:
    def rd():
        return json.loads(read_verified(settings, row.path, row.content_hash,
                                        what=f"job {row.job_id} summary"))
    return _job_check(settings, row, rd)


def _legacy_npz(settings: Settings, path: str, content_hash: str, what: str):
    import io

    data = read_verified(settings, path, content_hash, what=what)
    return np.load(io.BytesIO(data), allow_pickle=False)


def load_event(settings: Settings, event: Event) -> ChannelSet:
    """The stored event as a :class:`ChannelSet` (channel ids as names, ``meta`` restored)."""
    chans = event.channels
    cmeta = [{k: v for k, v in (dict(c.meta or {}, title=c.title, source=c.source,
                                     sha256=c.file_hash)).items() if k != STORE_META_KEY}
             for c in chans]
    what = f"event {event.id} ({event.name!r})"
    arrays: list[np.ndarray]
    if event.array_path.endswith(".npz"):
        with _legacy_npz(settings, event.array_path, event.content_hash, what) as z:
            arrays = [np.asarray(z[f"c{i}"]) for i in range(len(chans))]
    else:
        r = open_group(settings, event.array_path, _event_store_meta(event), what=what)
        arrays = [r.read(i) for i in range(len(chans))]
    return ChannelSet([Channel(name=c.name, units=c.units, dt=float(c.dt), data=a,
                               t0=float(c.t0), meta=m)
                       for c, a, m in zip(chans, arrays, cmeta, strict=True)], name=event.name)


def _event_store_meta(event: Event) -> dict[str, Any]:
    m = (event.channels[0].meta or {}).get(STORE_META_KEY) if event.channels else None
    if not m:
        raise CorruptData(f"event {event.id}: the container's header hash is not recorded")
    return m


def event_channel_envelope(settings: Settings, event: Event, idx: int, **kw: Any) -> dict:
    from backend.services.events import envelope

    c = event.channels[idx]
    what = f"event {event.id} ({event.name!r})"
    if event.array_path.endswith(".npz"):
        with _legacy_npz(settings, event.array_path, event.content_hash, what) as z:
            data = np.asarray(z[f"c{idx}"])
        return envelope(data, t0=c.t0, dt=c.dt, **kw)
    return open_group(settings, event.array_path, _event_store_meta(event),
                      what=what).envelope(idx, **kw)


def load_group(settings: Settings, s: Session, row: Result) -> ChannelSet:
    """A result group as a :class:`ChannelSet` (recomputed when it is derived)."""
    if row.format == "derived":
        return _derived(settings, s, row)
    meta = row.meta
    what = f"job {row.job_id} result {row.group!r}"

    def rd() -> list[np.ndarray]:
        if row.format == "npz":
            with _legacy_npz(settings, row.path, row.content_hash, what) as z:
                return [np.asarray(z[f"c{i}"]) for i in range(len(meta["channels"]))]
        r = open_group(settings, row.path, meta, what=what)
        return [r.read(i) for i in range(len(meta["channels"]))]

    arrays = _job_check(settings, row, rd)
    return ChannelSet([Channel(name=c["name"], units=c.get("units", ""), dt=float(meta["dt"]),
                               data=a, t0=float(meta.get("t0", 0.0)))
                       for c, a in zip(meta["channels"], arrays, strict=True)], name=row.group)


def channel_envelope(settings: Settings, s: Session, row: Result, idx: int,
                     **kw: Any) -> dict:
    """Plot samples of one channel of a result group (pyramid-backed for stored groups)."""
    from backend.services.events import envelope

    meta = row.meta
    if row.format == "vcg":
        what = f"job {row.job_id} result {row.group!r}"
        return _job_check(settings, row,
                          lambda: open_group(settings, row.path, meta, what=what)
                          .envelope(idx, **kw))
    cs = load_group(settings, s, row)
    c = cs.channels[idx]
    return envelope(c.data, t0=c.t0, dt=c.dt, **kw)


# -- derived groups -------------------------------------------------------------------------
_CACHE: OrderedDict[tuple[int, str], dict[str, ChannelSet]] = OrderedDict()
_CACHE_MAX = 6
_CACHE_LOCK = threading.Lock()
_KEY_LOCKS: dict[tuple[int, str], threading.Lock] = {}


def _derived(settings: Settings, s: Session, row: Result) -> ChannelSet:
    job = s.get(Job, row.job_id)
    if job is None:
        raise LookupError(f"job {row.job_id} does not exist")
    src = (row.meta or {}).get("source", "drivefile")
    if src == "event":
        from backend.services.pipeline import DRIVE_CHANNELS

        ev = s.get(Event, job.event_id) if job.event_id is not None else None
        if ev is None:
            raise LookupError(f"job {job.id}: its event {job.event_id} no longer exists")
        return load_event(settings, ev).select(DRIVE_CHANNELS)
    key = (job.id, src)
    with _CACHE_LOCK:
        got = _CACHE.get(key)
        if got is not None:
            _CACHE.move_to_end(key)
        lock = _KEY_LOCKS.setdefault(key, threading.Lock())
    if got is None:
        with lock:  # one recomputation per job and source at a time
            with _CACHE_LOCK:
                got = _CACHE.get(key)
            if got is None:
                got = _recompute(settings, s, job, src)
                with _CACHE_LOCK:
                    _CACHE[key] = got
                    while len(_CACHE) > _CACHE_MAX:
                        _CACHE.popitem(last=False)
    if row.group not in got:
        raise LookupError(f"job {job.id}: the recomputation has no group {row.group!r}")
    return got[row.group]


def _recompute(settings: Settings, s: Session, job: Job, src: str) -> dict[str, ChannelSet]:
    """Re-run the deterministic stage that produced ``src`` groups (bit-exact inputs)."""
    from backend.services.jobs import _inputs
    from backend.services.pipeline import DRIVE_CHANNELS, _drivefile, _shake

    inp = _inputs(settings, job.id)
    log.info("job %s: recomputing its %s plot arrays", job.id, src)
    if src == "drivefile":
        return dict(_drivefile(inp, lambda f, m: None).arrays or {})
    drive = inp.drive
    if drive is None:
        own = s.scalar(select(Result).where(Result.job_id == job.id, Result.group == "drive"))
        if own is not None:
            drive = load_group(settings, s, own)
        elif inp.event is not None:
            drive = inp.event.select(DRIVE_CHANNELS)
        else:
            raise LookupError(f"job {job.id}: no drive file to recompute its motion from")
    res, _modal = _shake(drive, inp, lambda f, m: None)
    return {"motion": res.motion}


def forget_derived(job_ids: list[int]) -> None:
    """Drop cached recomputations of deleted jobs."""
    with _CACHE_LOCK:
        for k in [k for k in _CACHE if k[0] in set(job_ids)]:
            _CACHE.pop(k, None)


# -- keys ---------------------------------------------------------------------------------
def result_keys(s: Session, job_ids: list[int]) -> list[str]:
    if not job_ids:
        return []
    return [p for p in s.scalars(select(Result.path).where(Result.job_id.in_(job_ids))) if p]


def event_keys(event: Event) -> list[str]:
    return sorted({k for k in [event.array_path, *(c.file_path for c in event.channels)] if k})
