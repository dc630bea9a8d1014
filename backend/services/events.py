"""Event ingestion: many DAC files or one RPC III file → one stored event.

Every file is parsed (and the channels checked against each other) before anything is
stored; a bad file raises :class:`vmast.errors.InputError` naming it. Stored files are
named by the SHA-256 of their content: the client's file name is only sanitised and kept
for display.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass
from pathlib import PurePosixPath

import numpy as np
from sqlalchemy.orm import Session

from backend.models import Event, EventChannel
from backend.settings import Settings
from backend.storage import sha256
from vmast.errors import FileFormatError, InputError
from vmast.io.channel import Channel

__all__ = ["UploadedFile", "safe_filename", "ingest_event",
           "remove_unreferenced", "envelope",
           "RPC3_SUFFIXES", "EventInUse"]

RPC3_SUFFIXES = (".rsp", ".drv", ".tim", ".rpc")
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06", b"PK\x07\x08")


class EventInUse(InputError):
    """An event that jobs still refer to."""


@dataclass(frozen=True)
class UploadedFile:
    filename: str
    data: bytes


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


def _split_event_filename(filename: str) -> tuple[str, str]:
    try:
        from vmast.io import split_event_filename
    except ImportError:  # the I/O layer's helper; same rule: "<event>_<channel id>.dac"
        stem = PurePosixPath(filename).stem
        m = re.match(r"^(.*)_([^_]+)$", stem)
        return (m.group(1), m.group(2)) if m else (stem, stem)
    return split_event_filename(filename)


def _kind(f: UploadedFile) -> str:
    low = f.filename.lower()
    if f.data[:4] in _ZIP_MAGIC or low.endswith((".zip", ".gz", ".tgz", ".7z", ".tar")):
        raise FileFormatError(f"{f.filename}: archives are not accepted; upload the DAC or "
                              "RPC III files themselves")
    if low.endswith(RPC3_SUFFIXES) or f.data[:6] == b"FORMAT":
        return "rpc3"
    return "dac"


def _parse(files: list[UploadedFile]) -> tuple[str, list[tuple[Channel, str, UploadedFile]],
                                              str]:
    """Parse every file; return (kind, [(channel, channel id, file)], default event name)."""
    from vmast.io.dac import parse_dac
    from vmast.io.rpc3 import parse_rpc3

    if not files:
        raise InputError("no files: send one or more DAC files or one RPC III file in 'files'")
    kinds = [_kind(f) for f in files]
    if "rpc3" in kinds:
        if len(files) > 1:
            rpc = files[kinds.index("rpc3")].filename
            raise InputError(f"{rpc}: an RPC III file holds a whole event and must be uploaded "
                             f"alone (got {len(files)} files)")
        f = files[0]
        chans = parse_rpc3(f.data, source=f.filename)
        if not chans:
            raise FileFormatError(f"{f.filename}: the RPC III file holds no channels")
        out = [(c, c.name, f) for c in chans]
        return "rpc3", out, PurePosixPath(f.filename).stem
    out = []
    event_names = []
    for f in files:
        if not f.data:
            raise FileFormatError(f"{f.filename}: the file is empty")
        c = parse_dac(f.data, source=f.filename)
        ev, cid = _split_event_filename(f.filename)
        event_names.append(ev)
        out.append((c, cid, f))
    return "dac", out, event_names[0]


def _check_consistent(parsed: list[tuple[Channel, str, UploadedFile]]) -> None:
    c0, id0, f0 = parsed[0]
    seen: dict[str, str] = {}
    for c, cid, f in parsed:
        if cid in seen:
            raise InputError(f"{f.filename}: channel id {cid!r} is also given by {seen[cid]}")
        seen[cid] = f.filename
        if not np.isclose(c.dt, c0.dt, rtol=1e-9, atol=0.0):
            raise InputError(f"{f.filename}: sample rate {c.fs:g} Hz differs from "
                             f"{c0.fs:g} Hz of {f0.filename}: mismatched files")
        if c.n != c0.n:
            raise InputError(f"{f.filename}: {c.n} samples but {f0.filename} has {c0.n}: "
                             "mismatched files (all channels of an event must have equal length)")
        if not np.isclose(c.t0, c0.t0, rtol=0.0, atol=0.5 * c0.dt):
            raise InputError(f"{f.filename}: start time {c.t0:g} s differs from {c0.t0:g} s "
                             f"of {f0.filename}: mismatched files")


def ingest_event(settings: Settings, s: Session, files: list[UploadedFile], *,
                 name: str | None = None) -> Event:
    """Parse, check and store an uploaded event; return the new (flushed) row."""
    files = [UploadedFile(safe_filename(f.filename, fallback=f"file{i + 1}"), f.data)
             for i, f in enumerate(files)]
    kind, parsed, default_name = _parse(files)
    _check_consistent(parsed)
    ev_name = (name or "").strip()[:200] or default_name or "event"
    c0 = parsed[0][0]
    chans = [Channel(name=cid, units=c.units, dt=c0.dt, data=c.data, t0=c0.t0)
             for c, cid, _ in parsed]
    from backend.services.event_checks import channel_quality

    flags = channel_quality(chans)
    # everything parsed: now store the samples once, as one chunked container (the
    # uploaded files' hashes stay in the rows for provenance; their bytes are not kept twice)
    from backend.services.stored import STORE_META_KEY
    from backend.store import ensure_space, write_group

    ensure_space(settings, sum(c.data.nbytes for c in chans) // 2, what=f"event {ev_name!r}")
    arr_rel, arr_hash, arr_meta = write_group(
        settings, "events", [(c.name, c.units, c.data) for c in chans], dt=c0.dt, t0=c0.t0)
    hashes = {f.filename: sha256(f.data) for f in files}
    ev = Event(name=ev_name, kind=kind, n_samples=c0.n, rate_hz=c0.fs, duration_s=c0.duration,
               array_path=arr_rel, content_hash=arr_hash)
    for i, (c, cid, f) in enumerate(parsed):
        meta = {k: v for k, v in (c.meta or {}).items()
                if k not in ("source", "title") and isinstance(v, (str, int, float, bool,
                                                                    type(None)))}
        meta["quality"] = [q for q in flags if q["channel"] == cid]
        if i == 0:
            meta[STORE_META_KEY] = {"header_sha256": arr_meta["header_sha256"],
                                    "header_len": arr_meta["header_len"],
                                    "bytes": arr_meta["bytes"]}
        rel, h = arr_rel, hashes[f.filename]
        ev.channels.append(EventChannel(
            position=i, name=cid, title=str(c.meta.get("title") or c.name)[:300],
            units=c.units[:50], samples=c.n, rate_hz=c.fs, dt=c.dt, t0=c.t0, source=f.filename,
            file_path=rel, file_hash=h, meta=meta))
    s.add(ev)
    s.flush()
    return ev


def remove_unreferenced(settings: Settings, s: Session, paths: list[str]) -> list[str]:
    """Remove those stored files that no row refers to any more (nor a lease); return them."""
    from backend.services.housekeeping import remove_unreferenced_keys

    return remove_unreferenced_keys(settings, s, paths)


def envelope(data: np.ndarray, *, t0: float, dt: float, max_points: int | None,
             t_start: float | None = None, t_end: float | None = None) -> dict:
    """Samples for plotting: all of them, or a min/max envelope of at most ``max_points``.

    The envelope splits the window into ``max_points // 2`` buckets and keeps each
    bucket's minimum and maximum in time order, so peaks survive decimation. (Stored
    channels are read through their pyramid instead: :meth:`GroupReader.envelope`.)
    """
    from backend.store.chunked import array_envelope, window_indices

    i0, i1 = window_indices(len(data), t0, dt, t_start, t_end)
    return array_envelope(np.asarray(data[i0:i1]), t0=t0, dt=dt, max_points=max_points,
                          offset=i0)
