"""Event discovery: group measurement files into events.

* A folder of DAC files named ``<event>_<channel id>.dac`` groups into events: the
  thesis's ``lap_cpg010_10.dac`` is event ``lap_cpg010``, channel ``10`` (the split is
  at the last underscore). A DAC file without an underscore is an event of its own
  whose one channel id is the file stem.
* Reading a whole folder (``read_event(folder)``) that the last-underscore rule splits
  into several events, but whose files are all named ``<folder name>_<id>.dac``, gives
  one event named after the folder (how :func:`vmast.io.write_timeseries` writes a
  folder, so channel ids such as ``A_x`` survive the round trip).
* An RPC III file (``.rsp``, ``.drv``, ``.tim``, ``.rpc``) is one event named after its
  stem whose channel ids are its channel names (``DESC.CHAN_n``).

:func:`read_event` returns a :class:`ChannelSet` named after the event whose channel
names are the channel ids; each channel's ``meta`` keeps ``title``, ``source`` (file
name) and the header details of its reader, plus ``channel_id``.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

from vmast.errors import FileFormatError, InputError
from vmast.io.channel import Channel, ChannelSet
from vmast.io.dac import read_dac
from vmast.io.rpc3 import BLOCK, _records, parse_header, read_rpc3

__all__ = ["EventSource", "split_event_filename", "discover_events", "read_event",
           "RPC3_SUFFIXES", "DAC_SUFFIXES"]

DAC_SUFFIXES = (".dac",)
RPC3_SUFFIXES = (".rsp", ".drv", ".tim", ".rpc")
# two DAC files of one event must agree on the sample interval to this relative tolerance
# (their float32 headers may round 1/fs differently)
DT_RTOL = 1e-6


@dataclass(frozen=True)
class EventSource:
    """One event found on disk.

    Attributes
    ----------
    name : str
        Event name (``lap_cpg010``).
    files : tuple of Path
        DAC: one file per channel, in channel-id order; RPC III: the one file.
    kind : {"dac", "rpc3"}
    channel_ids : tuple of str
        DAC: the ids from the file names; RPC III: the channel names from the header
        (``DESC.CHAN_n``; empty when the header cannot be read — :func:`read_event`
        then reports the problem).
    """

    name: str
    files: tuple[Path, ...]
    kind: str
    channel_ids: tuple[str, ...] = ()


def _rpc3_channel_ids(path: Path) -> tuple[str, ...]:
    """Channel names of an RPC III file from its header alone (``()`` if unreadable)."""
    try:
        with open(path, "rb") as f:
            buf = f.read(BLOCK)
            head = dict(_records(buf, 0, 3))
            nblocks = int(head.get("NUM_HEADER_BLOCKS", "1"))
            if 1 < nblocks <= 4096:
                buf += f.read((nblocks - 1) * BLOCK)
        header, _ = parse_header(buf, source=path.name)
        n = int(header["CHANNELS"])
    except (OSError, FileFormatError, KeyError, ValueError):
        return ()
    return tuple(header.get(f"DESC.CHAN_{i}", "") or f"CHAN_{i}" for i in range(1, n + 1))


def _natural_key(s: str) -> tuple:
    return tuple((0, int(p), "") if p.isdigit() else (1, 0, p.lower())
                 for p in re.split(r"(\d+)", s) if p)


def split_event_filename(filename: str | os.PathLike) -> tuple[str, str]:
    """Split ``<event>_<channel id>.dac`` at the last underscore.

    >>> split_event_filename("lap_cpg010_10.dac")
    ('lap_cpg010', '10')

    Raises
    ------
    InputError
        When the name has no underscore or an empty event or channel part.
    """
    base = os.path.basename(os.fspath(filename))
    stem = os.path.splitext(base)[0]
    event, sep, chan = stem.rpartition("_")
    if not sep or not event or not chan:
        raise InputError(
            f"{base}: a DAC event file is named <event>_<channel id>.dac "
            "(e.g. lap_cpg010_10.dac)")
    return event, chan


def discover_events(folder: str | os.PathLike) -> list[EventSource]:
    """The events in ``folder`` (not recursive), sorted by name.

    Raises
    ------
    InputError
        When ``folder`` is not a directory.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder")
    dac: dict[str, list[tuple[str, Path]]] = {}
    rpc: list[Path] = []
    for p in sorted(folder.iterdir()):
        if not p.is_file() or p.name.startswith("."):
            continue
        suf = p.suffix.lower()
        if suf in DAC_SUFFIXES:
            try:
                event, chan = split_event_filename(p.name)
            except InputError:
                event, chan = p.stem, p.stem
            dac.setdefault(event, []).append((chan, p))
        elif suf in RPC3_SUFFIXES:
            rpc.append(p)
    out = []
    for event, items in dac.items():
        items.sort(key=lambda it: _natural_key(it[0]))
        out.append(EventSource(name=event, files=tuple(p for _, p in items), kind="dac",
                               channel_ids=tuple(c for c, _ in items)))
    taken = set(dac)
    for p in rpc:
        name = p.stem if p.stem not in taken else p.name
        taken.add(name)
        out.append(EventSource(name=name, files=(p,), kind="rpc3",
                               channel_ids=_rpc3_channel_ids(p)))
    out.sort(key=lambda e: _natural_key(e.name))
    return out


def _read_dac_event(src: EventSource) -> ChannelSet:
    ids = src.channel_ids or tuple(split_event_filename(p)[1] for p in src.files)
    chans: list[Channel] = []
    for cid, path in zip(ids, src.files, strict=True):
        ch = read_dac(path)
        if chans:
            ref = chans[0]
            if not math.isclose(ch.dt, ref.dt, rel_tol=DT_RTOL):
                raise FileFormatError(
                    f"{path.name}: sampled at {ch.fs:g} Hz but {ref.meta['source']} of the "
                    f"same event {src.name!r} at {ref.fs:g} Hz")
            if ch.n != ref.n:
                raise FileFormatError(
                    f"{path.name}: {ch.n} samples but {ref.meta['source']} of the same event "
                    f"{src.name!r} has {ref.n}")
            dt = ref.dt
        else:
            dt = ch.dt
        meta = dict(ch.meta, channel_id=cid, event=src.name)
        chans.append(Channel(name=cid, units=ch.units, dt=dt, data=ch.data, t0=ch.t0,
                             meta=meta))
    return ChannelSet(chans, name=src.name,
                      meta={"kind": "dac", "files": [p.name for p in src.files]})


def _read_rpc3_event(src: EventSource) -> ChannelSet:
    path = src.files[0]
    chans = []
    for ch in read_rpc3(path):
        chans.append(Channel(name=ch.name, units=ch.units, dt=ch.dt, data=ch.data, t0=ch.t0,
                             meta=dict(ch.meta, channel_id=ch.name, event=src.name)))
    try:
        return ChannelSet(chans, name=src.name, meta={"kind": "rpc3", "files": [path.name]})
    except InputError as e:
        raise FileFormatError(f"{path.name}: {e}") from None


def read_event(source: EventSource | str | os.PathLike, *, name: str | None = None) -> ChannelSet:
    """Read one event as a :class:`ChannelSet` whose channel names are the channel ids.

    Parameters
    ----------
    source : EventSource, folder, DAC file or RPC III file
        A folder: the event called ``name``, or its only event. A DAC file: the event it
        belongs to (all ``<event>_*.dac`` beside it). An RPC III file: that file. Other
        time-history files (``.mat``, ``.csv``, ``.npz``) are read as they are.
    name : str, optional
        Event to pick from a folder; for a file, renames the result.

    Raises
    ------
    FileFormatError
        Unreadable files, DAC files of one event with unequal rates or lengths (naming
        the file), duplicate channel names in an RPC III file.
    InputError
        No such event, or a folder with several events and no ``name``.
    """
    if isinstance(source, EventSource):
        src = source
    else:
        path = Path(source)
        if path.is_dir():
            events = discover_events(path)
            if not events:
                raise InputError(f"{path}: no DAC or RPC III files found")
            if name is not None:
                matches = [e for e in events if e.name == name]
                if not matches:
                    raise InputError(
                        f"{path}: no event {name!r}; found {', '.join(e.name for e in events)}")
                src = matches[0]
            elif len(events) == 1:
                src = events[0]
            elif (folder_event := _folder_event(path, events)) is not None:
                src = folder_event
            else:
                raise InputError(
                    f"{path}: holds {len(events)} events ({', '.join(e.name for e in events)}); "
                    "name one")
            return _read(src)
        suf = path.suffix.lower()
        if not path.exists():
            raise FileNotFoundError(f"{path}: no such file or folder")
        if suf in DAC_SUFFIXES:
            try:
                event, _ = split_event_filename(path.name)
            except InputError:
                src = EventSource(name=path.stem, files=(path,), kind="dac",
                                  channel_ids=(path.stem,))
            else:
                found = [e for e in discover_events(path.parent)
                         if e.kind == "dac" and e.name == event and path.name in
                         [p.name for p in e.files]]
                src = found[0] if found else EventSource(
                    name=event, files=(path,), kind="dac",
                    channel_ids=(split_event_filename(path.name)[1],))
        elif suf in RPC3_SUFFIXES:
            src = EventSource(name=path.stem, files=(path,), kind="rpc3")
        else:
            from vmast.io.timeseries import read_timeseries
            cs = read_timeseries(path)
            return cs if name is None else ChannelSet(cs.channels, name=name, meta=cs.meta)
    cs = _read(src)
    return cs if name is None or name == cs.name else ChannelSet(cs.channels, name=name,
                                                                 meta=cs.meta)


def _folder_event(folder: Path, events: list[EventSource]) -> EventSource | None:
    """The folder as one event when every file in it is a DAC named ``<folder>_<id>.dac``.

    This resolves the ambiguity of channel ids holding underscores (``drive_A_x.dac``
    splits into event ``drive_A``, channel ``x``) for folders written by
    :func:`vmast.io.write_timeseries`; it applies only when the last-underscore rule
    finds several events.
    """
    prefix = folder.name + "_"
    if any(e.kind != "dac" for e in events):
        return None
    files = [p for e in events for p in e.files]
    if not all(p.name.startswith(prefix) and len(p.stem) > len(prefix) for p in files):
        return None
    items = sorted(((p.stem[len(prefix):], p) for p in files),
                   key=lambda it: _natural_key(it[0]))
    return EventSource(name=folder.name, files=tuple(p for _, p in items), kind="dac",
                       channel_ids=tuple(c for c, _ in items))


def _read(src: EventSource) -> ChannelSet:
    if src.kind == "dac":
        return _read_dac_event(src)
    if src.kind == "rpc3":
        return _read_rpc3_event(src)
    raise InputError(f"event {src.name!r}: unknown kind {src.kind!r}")
