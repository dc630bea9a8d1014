"""Event ingestion: many DAC files or one RPC III file → one stored event.

Every file is parsed (and the channels checked against each other) before anything is
stored; a bad file raises :class:`vmast.errors.InputError` naming it. Stored files are
named by the SHA-256 of their content: the client's file name is only sanitised and kept
for display.
"""

from __future__ import annotations

import mmap
import re
import unicodedata
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import PurePosixPath

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Event, EventChannel, Job
from backend.settings import Settings
from backend.storage import write_file
from vmast.errors import FileFormatError, InputError
from vmast.io.channel import Channel

__all__ = ["UploadedFile", "safe_filename", "ingest_event", "delete_event",
           "remove_unreferenced", "envelope",
           "RPC3_SUFFIXES", "EventInUse"]

RPC3_SUFFIXES = (".rsp", ".drv", ".tim", ".rpc")
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06", b"PK\x07\x08")


class EventInUse(InputError):
    """An event that jobs still refer to."""


@dataclass(frozen=True)
class UploadedFile:
    """An uploaded file: its client-side name and its content (``bytes`` or an ``mmap`` of
    the spooled upload)."""

    filename: str
    data: bytes | mmap.mmap


def safe_filename(name: str | None, *, fallback: str = "upload") -> str:
    """A display-safe base name: no directories, no control characters, at most 200 chars.

    ``"../../etc/passwd"`` → ``"passwd"``; ``"C:\\\\x\\\\a.dac"`` → ``"a.dac"``.
    """
    s = unicodedata.normalize("NFKC", name or "")
    s = s.replace("\\", "/").split("/")[-1]
    s = "".join(ch for ch in s if ch.isprintable() and ch not in '<>:"|?*')
    s = re.sub(r"\s+", " ", s).strip(" .")
    if not s or s in {".", ".."}:
        s = fallback
    return s[:200]


def _no_nul(v):
    """Text from a file header without NUL padding (PostgreSQL cannot store NUL)."""
    return v.replace("\x00", "").strip() if isinstance(v, str) else v


def _split_event_filename(filename: str) -> tuple[str, str]:
    try:
        from vmast.io import split_event_filename
    except ImportError:  # the I/O layer's helper; same rule: "<event>_<channel id>.dac"
        stem = PurePosixPath(filename).stem
        m = re.match(r"^(.*)_([^_]+)$", stem)
        return (m.group(1), m.group(2)) if m else (stem, stem)
    return split_event_filename(filename)


#: files that hold a whole event (all channels) and are uploaded alone, by kind
WHOLE_EVENT_KINDS = {"rpc3": "RPC III", "mat": "MATLAB", "csv": "CSV"}
ACCEPTED = "DAC files (one per channel), or one RPC III (.rsp/.drv/.tim/.rpc), MAT or CSV file"
_STORED_SUFFIX = {"rpc3": ".rsp", "dac": ".dac", "mat": ".mat", "csv": ".csv"}


def _kind(f: UploadedFile) -> str:
    low = f.filename.lower()
    if f.data[:4] in _ZIP_MAGIC or low.endswith((".zip", ".gz", ".tgz", ".7z", ".tar")):
        raise FileFormatError(f"{f.filename}: archives are not accepted; upload {ACCEPTED}")
    if low.endswith(RPC3_SUFFIXES) or f.data[:6] == b"FORMAT":
        return "rpc3"
    if low.endswith(".mat") or f.data[:6] == b"MATLAB":
        return "mat"
    if low.endswith((".csv", ".txt")):
        return "csv"
    return "dac"


def _read_whole_file(f: UploadedFile, kind: str):
    """A MAT or CSV upload through the core's reader (which reads a path)."""
    import tempfile
    from pathlib import Path

    from vmast.io import read_csv, read_mat

    reader = read_mat if kind == "mat" else read_csv
    with tempfile.TemporaryDirectory(prefix="vmast-upload-") as tmp:
        p = Path(tmp) / f.filename
        with open(p, "wb") as out:
            out.write(f.data)
        return reader(p)


@dataclass(frozen=True)
class _Plan:
    kind: str
    default_name: str
    #: DAC: channel id of each file
    channel_ids: tuple[str, ...] = ()


def _plan(files: list[UploadedFile]) -> _Plan:
    """Check the upload's shape from the file names and magic bytes alone (no parsing):
    one whole-event file, or DAC files of one event."""
    if not files:
        raise InputError(f"no files: send {ACCEPTED} in 'files'")
    kinds = [_kind(f) for f in files]
    whole = [(k, f) for k, f in zip(kinds, files, strict=True) if k in WHOLE_EVENT_KINDS]
    if whole:
        k, f = whole[0]
        if len(files) > 1:
            raise InputError(f"{f.filename}: a {WHOLE_EVENT_KINDS[k]} file holds a whole event "
                             f"and must be uploaded alone (got {len(files)} files: "
                             f"{', '.join(x.filename for x in files[:10])})")
        return _Plan(k, PurePosixPath(f.filename).stem)
    by_event: dict[str, list[str]] = {}
    ids = []
    for f in files:
        if not f.data:
            raise FileFormatError(f"{f.filename}: the file is empty")
        ev, cid = _split_event_filename(f.filename)
        by_event.setdefault(ev, []).append(f.filename)
        ids.append(cid)
    if len(by_event) > 1:
        parts = "; ".join(f"{ev}: {', '.join(names[:5])}{' …' if len(names) > 5 else ''}"
                          for ev, names in by_event.items())
        raise InputError(f"the files belong to {len(by_event)} different events ({parts}); "
                         "upload one event at a time (DAC files are named "
                         "<event>_<channel id>.dac)")
    return _Plan("dac", next(iter(by_event)), tuple(ids))


def _channels(plan: _Plan, files: list[UploadedFile]
              ) -> Iterator[tuple[Channel, str, UploadedFile]]:
    """The upload's channels one at a time: (channel, channel id, file)."""
    from vmast.io.dac import parse_dac
    from vmast.io.rpc3 import iter_rpc3

    if plan.kind == "rpc3":
        f = files[0]
        for c in iter_rpc3(f.data, source=f.filename):
            yield c, c.name, f
    elif plan.kind in ("mat", "csv"):
        f = files[0]
        for c in _read_whole_file(f, plan.kind).channels:
            yield c, c.name, f
    else:
        for f, cid in zip(files, plan.channel_ids, strict=True):
            yield parse_dac(f.data, source=f.filename), cid, f


@dataclass(frozen=True)
class _Parsed:
    """What is kept of a channel once its samples are written (no samples)."""

    cid: str
    file: UploadedFile
    units: str
    title: str
    n: int
    dt: float
    fs: float
    t0: float
    meta: dict
    quality: list = field(default_factory=list)


def _check_against(first: _Parsed | None, seen: dict[str, str], p: _Parsed) -> None:
    f = p.file
    if p.cid in seen:
        raise InputError(f"{f.filename}: channel id {p.cid!r} is also given by {seen[p.cid]}")
    seen[p.cid] = f.filename
    if first is None:
        return
    f0 = first.file
    if not np.isclose(p.dt, first.dt, rtol=1e-9, atol=0.0):
        raise InputError(f"{f.filename}: sample rate {p.fs:g} Hz differs from "
                         f"{first.fs:g} Hz of {f0.filename}: mismatched files")
    if p.n != first.n:
        raise InputError(f"{f.filename}: {p.n} samples but {f0.filename} has {first.n}: "
                         "mismatched files (all channels of an event must have equal length)")
    if not np.isclose(p.t0, first.t0, rtol=0.0, atol=0.5 * first.dt):
        raise InputError(f"{f.filename}: start time {p.t0:g} s differs from {first.t0:g} s "
                         f"of {f0.filename}: mismatched files")


def ingest_event(settings: Settings, s: Session, files: list[UploadedFile], *,
                 name: str | None = None) -> Event:
    """Parse, check and store an uploaded event; return the new (flushed) row.

    Channels are parsed one at a time and written into the event's NPZ (a temporary file
    until every file has been parsed and checked), so memory holds one channel's samples,
    not the whole event (:mod:`backend.services.uploads`).
    """
    from backend.services.event_checks import channel_quality
    from backend.services.uploads import NpzStreamWriter

    files = [UploadedFile(safe_filename(f.filename, fallback=f"file{i + 1}"), f.data)
             for i, f in enumerate(files)]
    plan = _plan(files)
    parsed: list[_Parsed] = []
    seen: dict[str, str] = {}
    with NpzStreamWriter(settings.events_dir) as npz:
        for c, cid, f in _channels(plan, files):
            p = _Parsed(cid=cid, file=f, units=c.units, title=str(c.meta.get("title") or c.name),
                        n=c.n, dt=c.dt, fs=c.fs, t0=c.t0, meta=dict(c.meta or {}))
            _check_against(parsed[0] if parsed else None, seen, p)
            # quality flags channel by channel (all of them would hold the whole event)
            p.quality.extend(channel_quality([Channel(name=cid, units=c.units, dt=c.dt,
                                                      data=c.data, t0=c.t0)]))
            npz.add(c.data)
            parsed.append(p)
            del c  # the samples are in the NPZ now
        if not parsed:
            raise FileFormatError(f"{files[0].filename}: the file holds no channels")
        # everything parsed: now store (content-hashed names, atomic renames)
        arr_rel, arr_hash = npz.commit(settings.data_dir, "events")
    kind = plan.kind
    ev_name = (name or "").strip()[:200] or plan.default_name or "event"
    c0 = parsed[0]
    stored: dict[str, tuple[str, str]] = {}
    for f in files:
        stored[f.filename] = write_file(settings.data_dir, "events/raw", f.data,
                                        _STORED_SUFFIX[kind])
    ev = Event(name=ev_name, kind=kind, n_samples=c0.n, rate_hz=c0.fs,
               duration_s=c0.n * c0.dt, array_path=arr_rel, content_hash=arr_hash)
    for i, p in enumerate(parsed):
        meta = {k: _no_nul(v) for k, v in p.meta.items()
                if k not in ("source", "title") and isinstance(v, (str, int, float, bool,
                                                                    type(None)))}
        meta["quality"] = [q for q in p.quality if q["channel"] == p.cid]
        rel, h = stored[p.file.filename]
        ev.channels.append(EventChannel(
            position=i, name=p.cid, title=_no_nul(p.title)[:300], units=_no_nul(p.units)[:50],
            samples=p.n, rate_hz=p.fs, dt=p.dt, t0=p.t0, source=p.file.filename,
            file_path=rel, file_hash=h, meta=meta))
    s.add(ev)
    s.flush()
    return ev


def delete_event(s: Session, event: Event) -> list[str]:
    """Delete an event unless jobs refer to it (their results must stay reproducible).

    Returns the stored files it referenced; pass them to :func:`remove_unreferenced` after
    the transaction commits.
    """
    used = s.scalars(select(Job.id).where(Job.event_id == event.id).limit(20)).all()
    if used:
        raise EventInUse(f"event {event.id} ({event.name!r}) is used by job(s) "
                         f"{', '.join(map(str, used))}; delete those results first")
    files = [event.array_path, *(c.file_path for c in event.channels)]
    s.delete(event)
    return sorted(set(files))


def remove_unreferenced(settings: Settings, s: Session, paths: list[str]) -> list[str]:
    """Unlink those stored event files that no row refers to any more; return them."""
    from backend.storage import resolve

    removed = []
    for rel in paths:
        still = s.scalar(select(Event.id).where(Event.array_path == rel).limit(1)) or \
            s.scalar(select(EventChannel.id).where(EventChannel.file_path == rel).limit(1))
        if still is None:
            try:
                resolve(settings.data_dir, rel).unlink()
                removed.append(rel)
            except FileNotFoundError:
                pass
    return removed


def envelope(data: np.ndarray, *, t0: float, dt: float, max_points: int | None,
             t_start: float | None = None, t_end: float | None = None) -> dict:
    """Samples for plotting: all of them, or a min/max envelope of at most ``max_points``.

    The envelope splits the window into ``max_points // 2`` buckets and keeps each
    bucket's minimum and maximum in time order, so peaks survive decimation.
    """
    n_all = len(data)
    i0 = 0 if t_start is None else int(np.clip(np.floor((t_start - t0) / dt), 0, n_all))
    i1 = n_all if t_end is None else int(np.clip(np.ceil((t_end - t0) / dt) + 1, i0, n_all))
    y = np.asarray(data[i0:i1], dtype=np.float64)
    n = len(y)
    # max, min and RMS of every sample in the window (an envelope keeps max/min but not RMS)
    stats = ({"max": float(y.max()), "min": float(y.min()),
              "rms": float(np.sqrt(np.mean(y * y)))} if n else None)
    if max_points is None or n <= max_points or n == 0:
        idx = np.arange(i0, i1)
        return {"envelope": False, "n": n, "t": (t0 + idx * dt).tolist(), "y": y.tolist(),
                "stats": stats}
    nb = max(1, max_points // 2)
    b = -(-n // nb)  # ceil
    pad = nb * b - n
    yp = np.concatenate([y, np.full(pad, y[-1])]) if pad else y
    blocks = yp.reshape(nb, b)
    amin = np.minimum(blocks.argmin(axis=1), b - 1)
    amax = blocks.argmax(axis=1)
    base = np.arange(nb) * b
    lo, hi = base + amin, base + amax
    first = np.minimum(lo, hi)
    second = np.maximum(lo, hi)
    pos = np.stack([first, second], axis=1).reshape(-1)
    pos = np.minimum(pos, n - 1)
    # drop duplicates when min and max coincide (flat bucket)
    keep = np.ones(len(pos), dtype=bool)
    keep[1:] = pos[1:] != pos[:-1]
    pos = pos[keep]
    return {"envelope": True, "n": n, "t": (t0 + (pos + i0) * dt).tolist(),
            "y": y[pos].tolist(), "stats": stats}
