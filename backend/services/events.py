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
from sqlalchemy.orm import Session

from backend.models import Event, EventChannel
from backend.settings import Settings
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
    data: bytes | mmap.mmap  # bytes, or an mmap of the spooled upload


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


_WHAT = {"rpc3": "an RPC III file", "dac": "a DAC file", "mat": "a MATLAB file",
         "csv": "a CSV file"}


def _not_expected(f: UploadedFile, kind: str, exc: FileFormatError) -> FileFormatError:
    """The reader's error, led by what kind of file was expected ("x.dac: not a DAC file:
    …"), the file name said once; errors in the samples of a real file are kept as they are."""
    msg = str(exc)
    detail = msg.removeprefix(f"{f.filename}: ").removesuffix(": not a DAC file?")
    for lead in ("not an RPC III file ", "not a DAC file "):
        if detail.startswith(lead + "("):
            detail = detail.removeprefix(lead)[1:].removesuffix(")")
    if any(w in detail for w in ("NaN", "infinite", "non-finite")):
        return exc
    low = f.filename.lower()
    if kind == "dac" and not low.endswith(".dac"):
        return FileFormatError(f"{f.filename}: not a DAC, RPC III, MAT or CSV file (the upload "
                               f"takes {ACCEPTED}): {detail}")
    return FileFormatError(f"{f.filename}: not {_WHAT[kind]}: {detail}")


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
    from backend.services.uploads import drop_pages
    from vmast.io.dac import parse_dac
    from vmast.io.rpc3 import iter_rpc3

    if plan.kind == "rpc3":
        f = files[0]
        try:
            # (the parser drops the mapped pages of each block of groups it has decoded)
            for c in iter_rpc3(f.data, source=f.filename):
                yield c, c.name, f
        except FileFormatError as e:
            raise _not_expected(f, "rpc3", e) from None
    elif plan.kind in ("mat", "csv"):
        f = files[0]
        try:
            whole = _read_whole_file(f, plan.kind)
        except FileFormatError as e:
            raise _not_expected(f, plan.kind, e) from None
        for c in whole.channels:
            yield c, c.name, f
    else:
        for f, cid in zip(files, plan.channel_ids, strict=True):
            try:
                c = parse_dac(f.data, source=f.filename)
            except FileFormatError as e:
                raise _not_expected(f, "dac", e) from None
            drop_pages(f.data)  # the samples are copied out: the file's pages can go
            yield c, cid, f
            del c  # parse the next channel without holding this one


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


class _LazyChannels:
    """The upload's channels for :func:`backend.store.write_group`, parsed one at a time
    while the container is encoded (each channel's samples are dropped once compressed), and
    checked against each other on the way; ``parsed`` keeps what the rows need."""

    def __init__(self, plan: _Plan, files: list[UploadedFile]) -> None:
        self.plan, self.files = plan, files
        self.parsed: list[_Parsed] = []
        self._first: tuple[str, str, np.ndarray] | None = None
        self._n = 0

    def _iter(self) -> Iterator[tuple[str, str, np.ndarray]]:
        from backend.services.event_checks import channel_quality

        seen: dict[str, str] = {}
        for c, cid, f in _channels(self.plan, self.files):
            p = _Parsed(cid=cid, file=f, units=c.units, title=str(c.meta.get("title") or c.name),
                        n=c.n, dt=c.dt, fs=c.fs, t0=c.t0, meta=dict(c.meta or {}))
            _check_against(self.parsed[0] if self.parsed else None, seen, p)
            # quality flags channel by channel (all of them would hold the whole event)
            p.quality.extend(channel_quality([Channel(name=cid, units=c.units, dt=c.dt,
                                                      data=c.data, t0=c.t0)]))
            self.parsed.append(p)
            units, data = c.units, c.data
            del c
            yield cid, units, data
            del data  # the encoder is done with it: the next channel takes its place
        if not self.parsed:
            raise FileFormatError(f"{self.files[0].filename}: the file holds no channels")

    def first(self) -> tuple[str, str, np.ndarray]:
        if self._first is None:
            it = self._iter()
            self._first = next(it)
            self._rest = it
        return self._first

    def __len__(self) -> int:  # only "not empty" is asked
        return 1

    def __getitem__(self, i: int) -> tuple[str, str, np.ndarray]:
        if i != 0:
            raise IndexError(i)
        return self.first()

    def __iter__(self) -> Iterator[tuple[str, str, np.ndarray]]:
        yield self.first()
        self._first = (self._first[0], self._first[1], np.empty(0))  # drop its samples
        yield from self._rest


def ingest_event(settings: Settings, s: Session, files: list[UploadedFile], *,
                 name: str | None = None) -> Event:
    """Parse, check and store an uploaded event; return the new (flushed) row.

    Channels are parsed one at a time (from the spooled upload, no copy) while the event's
    chunked container is encoded, so memory holds one channel's samples plus the compressed
    container, not the whole event as float64 (:class:`_LazyChannels`).
    """
    from backend.services.stored import STORE_META_KEY
    from backend.services.uploads import sha256_dropping
    from backend.store import ensure_space, write_group
    from vmast.quality import check_key

    files = [UploadedFile(safe_filename(f.filename, fallback=f"file{i + 1}"), f.data)
             for i, f in enumerate(files)]
    plan = _plan(files)
    ev_name = (name or "").strip()[:200] or plan.default_name or "event"
    ensure_space(settings, sum(len(f.data) for f in files), what=f"event {ev_name!r}")
    lazy = _LazyChannels(plan, files)
    c0 = lazy.first()
    first = lazy.parsed[0]
    arr_rel, arr_hash, arr_meta = write_group(settings, "events", lazy, dt=first.dt,
                                              t0=first.t0)
    del c0
    parsed = lazy.parsed
    hashes = {}
    for f in files:
        hashes[f.filename] = sha256_dropping(f.data)   # its pages dropped as it goes
    ev = Event(name=ev_name, kind=plan.kind, n_samples=first.n, rate_hz=first.fs,
               duration_s=first.n * first.dt, array_path=arr_rel, content_hash=arr_hash)
    for i, p in enumerate(parsed):
        meta = {k: _no_nul(v) for k, v in p.meta.items()
                if k not in ("source", "title") and isinstance(v, (str, int, float, bool,
                                                                    type(None)))}
        meta["quality"] = [q for q in p.quality if q["channel"] == p.cid]
        meta["quality_key"] = check_key()    # what found them (jobs reuse them while it holds)
        if i == 0:
            meta[STORE_META_KEY] = {"header_sha256": arr_meta["header_sha256"],
                                    "header_len": arr_meta["header_len"],
                                    "bytes": arr_meta["bytes"]}
        ev.channels.append(EventChannel(
            position=i, name=p.cid, title=_no_nul(p.title)[:300], units=_no_nul(p.units)[:50],
            samples=p.n, rate_hz=p.fs, dt=p.dt, t0=p.t0, source=p.file.filename,
            file_path=arr_rel, file_hash=hashes[p.file.filename], meta=meta))
    s.add(ev)
    s.flush()
    return ev


def remove_unreferenced(settings: Settings, s: Session, paths: list[str]) -> list[str]:
    """Remove those stored files that no row refers to any more (nor a lease); return them."""
    from backend.services.housekeeping import remove_unreferenced_keys

    return remove_unreferenced_keys(settings, s, paths)


def envelope(data: np.ndarray, *, t0: float, dt: float, max_points: int | None,
             t_start: float | None = None, t_end: float | None = None,
             as_arrays: bool = False) -> dict:
    """Samples for plotting: all of them, or a min/max envelope of at most ``max_points``.

    The envelope splits the window into ``max_points // 2`` buckets and keeps each
    bucket's minimum and maximum in time order, so peaks survive decimation. (Stored
    channels are read through their pyramid instead: :meth:`GroupReader.envelope`.)
    """
    from backend.store.chunked import array_envelope, window_indices

    i0, i1 = window_indices(len(data), t0, dt, t_start, t_end)
    return array_envelope(np.asarray(data[i0:i1]), t0=t0, dt=dt, max_points=max_points,
                          offset=i0, as_arrays=as_arrays)
