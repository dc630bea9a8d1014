"""Can an event make a drive file? Its status, the reasons, and a suggested channel map.

A drive file needs three triaxial accelerometers: nine acceleration channels (g, m/s² or
mm/s²) of one rate and length, named by a vehicle file's ``accelerometers.<X>.channels``.
:func:`event_readiness` gives an event one status with reasons people can act on:

``ready``
    A vehicle maps nine acceleration channels of the event.
``needs mapping``
    Nine or more acceleration channels, but no vehicle names them (map them:
    :func:`suggest_mapping`, the dashboard's mapping dialog, ``vmast map``).
``not accelerations``
    Fewer than nine acceleration channels (e.g. wheel forces in N).
``drive file``
    Channels ``A_x … C_z`` in mm: an existing drive file, for shaking-only jobs.
``cannot run``
    Too short or sampled too slowly for the drive-file filters.

Works on channel descriptions (id, title, units, rate, samples), so the service can answer
without reading the samples.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from vmast.config.vehicle import VehicleConfig
from vmast.errors import ConfigError

__all__ = ["ChannelInfo", "EventReadiness", "MappingSuggestion", "acceleration_unit",
           "channel_infos", "event_readiness", "vehicle_problems", "suggest_mapping",
           "apply_mapping", "STATUSES", "DRIVE_CHANNELS"]

STATUSES = ("ready", "needs mapping", "not accelerations", "drive file", "cannot run")
DRIVE_CHANNELS = tuple(f"{a}_{x}" for a in "ABC" for x in "xyz")
#: fewest samples / lowest rate the default drive-file processing accepts
MIN_SAMPLES = 16
MIN_RATE_HZ = 2 * 80.0   # above twice the default 80 Hz low-pass

_ACC_UNITS = {
    "g": "g", "gn": "g", "g0": "g",
    "m/s^2": "m/s^2", "m/s²": "m/s^2", "m/s2": "m/s^2", "m/s**2": "m/s^2", "m/s/s": "m/s^2",
    "ms^-2": "m/s^2", "m s^-2": "m/s^2",
    "mm/s^2": "mm/s^2", "mm/s²": "mm/s^2", "mm/s2": "mm/s^2", "mm/s**2": "mm/s^2",
    "mm/s/s": "mm/s^2",
}
_KNOWN = {
    "N": "forces", "kN": "forces", "lbf": "forces", "Nm": "moments", "N.m": "moments",
    "N*m": "moments", "kNm": "moments", "mm": "displacements", "m": "displacements",
    "deg": "angles", "rad": "angles", "deg/s": "angular rates", "rad/s": "angular rates",
    "ue": "strains", "µe": "strains", "microstrain": "strains", "MPa": "stresses",
    "V": "voltages", "mV": "voltages", "bar": "pressures", "km/h": "speeds", "m/s": "speeds",
}
NEED = "a drive file needs 9 acceleration channels in g, m/s² or mm/s²"


def acceleration_unit(units: str) -> str | None:
    """``"g"``, ``"m/s^2"`` or ``"mm/s^2"`` for any common spelling of those, else None."""
    u = (units or "").strip()
    if u in ("G",):
        return "g"
    return _ACC_UNITS.get(u.lower().replace(" ", "")) or _ACC_UNITS.get(u.lower())


@dataclass(frozen=True)
class ChannelInfo:
    """What the checks need of one channel: its id (the name jobs use), title, units,
    sample rate [Hz] and length [samples]."""

    id: str
    title: str = ""
    units: str = ""
    rate_hz: float = 0.0
    samples: int = 0

    @property
    def label(self) -> str:
        """``"lhfx ("009 LHF Wheel Fore/A") [N]"`` — id and title together."""
        t = f" ({self.title!r})" if self.title and self.title != self.id else ""
        return f"{self.id}{t} [{self.units}]"


def channel_infos(channels: Iterable[Any]) -> list[ChannelInfo]:
    """ChannelInfo from :class:`vmast.io.Channel` objects (name = id, ``meta["title"]``) or
    from dicts with ``id``/``name``, ``title``, ``units``, ``rate``/``rate_hz``, ``samples``."""
    out = []
    for c in channels:
        if isinstance(c, ChannelInfo):
            out.append(c)
        elif isinstance(c, Mapping):
            out.append(ChannelInfo(id=str(c.get("id") if isinstance(c.get("id"), str)
                                          else c.get("name")),
                                   title=str(c.get("title") or ""), units=str(c.get("units") or ""),
                                   rate_hz=float(c.get("rate_hz") or c.get("rate") or 0.0),
                                   samples=int(c.get("samples") or 0)))
        else:
            out.append(ChannelInfo(id=c.name, title=str(c.meta.get("title") or c.name),
                                   units=c.units, rate_hz=c.fs, samples=c.n))
    return out


@dataclass(frozen=True)
class EventReadiness:
    """Status (one of :data:`STATUSES`), the reasons for it, and the vehicles that map it."""

    status: str
    reasons: tuple[str, ...]
    vehicles: tuple[str, ...] = ()
    acceleration_channels: int = 0

    @property
    def runnable(self) -> bool:
        return self.status == "ready"

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "reasons": list(self.reasons),
                "vehicles": list(self.vehicles),
                "acceleration_channels": self.acceleration_channels}


def _units_phrase(chans: list[ChannelInfo]) -> str:
    groups: dict[str, int] = {}
    for c in chans:
        groups[c.units or "no units"] = groups.get(c.units or "no units", 0) + 1
    parts = []
    for u, k in groups.items():
        what = "accelerations" if acceleration_unit(u) else _KNOWN.get(u)
        parts.append(f"{k} channel{'s' if k != 1 else ''} in {u}" + (f" ({what})" if what else ""))
    return ", ".join(parts)


def vehicle_problems(channels: Iterable[Any], vehicle: VehicleConfig) -> list[str]:
    """Why ``vehicle`` cannot take its accelerometer channels from these; [] if it can."""
    infos = channel_infos(channels)
    by_id = {c.id: c for c in infos}
    missing, wrong = [], []
    for acc_name, acc in vehicle.accelerometers.items():
        for axis, cid in zip("xyz", acc.channels, strict=True):
            c = by_id.get(cid)
            if c is None:
                missing.append(f"{cid!r} ({acc_name} {axis})")
            elif acceleration_unit(c.units) is None:
                wrong.append(f"{c.label} ({acc_name} {axis})")
    out = []
    if missing:
        out.append(f"vehicle {vehicle.name or '(unnamed)'!r} names channel id(s) "
                   f"{', '.join(missing)} that the event does not have (its ids: "
                   f"{', '.join(c.id for c in infos[:12])}{' …' if len(infos) > 12 else ''})")
    if wrong:
        out.append(f"channel(s) {', '.join(wrong)} are not accelerations")
    return out


def event_readiness(channels: Iterable[Any], vehicles: Mapping[str, VehicleConfig] | None = None,
                    *, problems_cache: dict | None = None) -> EventReadiness:
    """The status of an event for drive-file jobs, with reasons (module docstring).

    Parameters
    ----------
    channels : iterable of Channel, ChannelInfo or dict
    vehicles : mapping of label → VehicleConfig, optional
        The vehicle setups a job could use; ``ready`` needs one that maps the event.
    problems_cache : dict, optional
        Kept by the caller across the events of one listing, with the same ``vehicles``: each
        vehicle's :func:`vehicle_problems` is found once per channel layout (ids, titles and
        units in order), not once per event (events from one logger set-up share it).
    """
    infos = channel_infos(channels)
    ids = {c.id for c in infos}
    if not infos:
        return EventReadiness("not accelerations", ("the event has no channels; " + NEED,))
    if set(DRIVE_CHANNELS) <= ids and all(
            next(c for c in infos if c.id == d).units == "mm" for d in DRIVE_CHANNELS):
        return EventReadiness("drive file", ("channels A_x … C_z in mm: a drive file for "
                                             "shaking-only jobs",))
    acc = [c for c in infos if acceleration_unit(c.units)]
    n = len(infos)
    if len(acc) < 9:
        if not acc:
            what = _units_phrase(infos)
            first = f"{what}: " + ("not accelerations" if n > 0 else "")
        else:
            first = f"{_units_phrase(infos)}: only {len(acc)} acceleration channel" \
                    f"{'s' if len(acc) != 1 else ''}"
        return EventReadiness("not accelerations", (f"{first}; {NEED}",),
                              acceleration_channels=len(acc))
    rate = min(c.rate_hz for c in acc)
    length = min(c.samples for c in acc)
    bad = []
    if 0 < rate < MIN_RATE_HZ:
        bad.append(f"sampled at {rate:g} Hz; the drive file's 80 Hz low-pass needs more than "
                   f"{MIN_RATE_HZ:g} Hz")
    if 0 < length < MIN_SAMPLES:
        bad.append(f"{length} samples; a drive file needs at least {MIN_SAMPLES}")
    if bad:
        return EventReadiness("cannot run", tuple(bad), acceleration_channels=len(acc))
    units = sorted({acceleration_unit(c.units) or "" for c in acc})
    ok = []
    why = []
    layout = (tuple((c.id, c.title, c.units) for c in infos)
              if problems_cache is not None and vehicles else None)
    for label, v in (vehicles or {}).items():
        if layout is None:
            probs = vehicle_problems(infos, v)
        else:
            probs = problems_cache.get((layout, label))
            if probs is None:
                probs = problems_cache[(layout, label)] = vehicle_problems(infos, v)
        if probs:
            why.append(f"{label}: {probs[0]}")
        else:
            ok.append(label)
    head = f"{len(acc)} acceleration channels in {', '.join(units)}"
    if ok:
        return EventReadiness("ready", (f"{head}; mapped by {', '.join(ok)}",), tuple(ok),
                              len(acc))
    if not vehicles:
        return EventReadiness("needs mapping", (f"{head}; no vehicle setup yet: map the "
                                                "channels to accelerometers A, B, C",),
                              acceleration_channels=len(acc))
    return EventReadiness("needs mapping",
                          (f"{head}; no vehicle setup names its channel ids: map them to "
                           "accelerometers A, B, C", *why[:3]), acceleration_channels=len(acc))


# --------------------------------------------------------------------------- suggestion

_AXIS_WORDS = {"x": ("fore", "aft", "long", "longitudinal", "fx"),
               "y": ("lat", "lateral", "side", "fy"),
               "z": ("vert", "vertical", "up", "fz")}


def _axis_and_location(text: str) -> tuple[str, str] | None:
    """(axis, location key) from a title or id such as ``"LHF acc x"``, ``"A_x"``,
    ``"lhfx"``, ``"ACC_76zGlob"``, ``"Front subframe Z"`` or ``"LHF Wheel Fore/A"``."""
    t = text.strip()
    if not t:
        return None
    toks = [w for w in re.split(r"[^0-9A-Za-z]+", t) if w]
    # 1. a token that is only the axis letter: "LHF acc x", "A_x", "B-Y"
    for i in range(len(toks) - 1, -1, -1):
        if toks[i].lower() in ("x", "y", "z"):
            rest = toks[:i] + toks[i + 1:]
            return toks[i].lower(), " ".join(rest).lower()
    # 2. digits followed by the axis letter inside a token: "ACC_76zGlob", "acc1x"
    for i, w in enumerate(toks):
        m = re.fullmatch(r"([A-Za-z]*\d+)([xyzXYZ])([A-Z][a-z]*)?", w)
        if m:
            rest = toks[:i] + [m.group(1) + (m.group(3) or "")] + toks[i + 1:]
            return m.group(2).lower(), " ".join(rest).lower()
    # 3. a location code ending in the axis letter: "lhfx", "LHFX"
    for i in range(len(toks) - 1, -1, -1):
        w = toks[i]
        if len(w) >= 3 and w[-1].lower() in "xyz" and w[:-1].isalpha() and (
                w[:-1].isupper() or w[:-1].islower()):
            rest = toks[:i] + [w[:-1]] + toks[i + 1:]
            return w[-1].lower(), " ".join(rest).lower()
    # 4. words: "LHF Wheel Fore/A(ft)", "... Lateral", "... Vertical"
    low = [w.lower() for w in toks]
    for axis, words in _AXIS_WORDS.items():
        for i, w in enumerate(low):
            if w in words:
                rest = [x for j, x in enumerate(low) if j != i and x not in ("a", "aft")]
                return axis, " ".join(rest)
    return None


@dataclass(frozen=True)
class MappingSuggestion:
    """A proposed ``accelerometers.<X>`` channel map.

    Attributes
    ----------
    accelerometers : dict
        ``{"A": {"channels": [id_x, id_y, id_z], "polarity": [1, 1, 1], "units": [...],
        "titles": [...]}, ...}`` for the accelerometers that could be filled.
    basis : str
        ``"titles"`` (location and axis read from titles or ids), ``"numeric ids"`` (ids
        1, 2, 3, … in order) or ``"channel order"`` (a guess: check it).
    missing : list of str
        ``"C_x"`` … for the axes no channel was found for.
    notes : list of str
    """

    accelerometers: dict[str, dict[str, list]]
    basis: str
    missing: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return not self.missing

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def suggest_mapping(channels: Iterable[Any], *, accelerometers: Iterable[str] = ("A", "B", "C")
                    ) -> MappingSuggestion:
    """Propose which channel is x, y, z of each accelerometer.

    From the titles (then the ids): channels whose text names the same location with axes
    x, y and z form one triaxial accelerometer, in the order they appear; otherwise
    numeric ids in ascending order, three per accelerometer; otherwise the acceleration
    channels in file order (a guess, said so in ``notes``). Polarity is +1; units are the
    channel's own.
    """
    names = list(accelerometers)
    infos = channel_infos(channels)
    acc = [c for c in infos if acceleration_unit(c.units)]
    notes: list[str] = []
    pool = acc if len(acc) >= 3 else infos
    if len(acc) < len(infos):
        skipped = [c.label for c in infos if c not in acc]
        if skipped and acc:
            notes.append(f"not accelerations, left out: {', '.join(skipped[:6])}"
                         f"{' …' if len(skipped) > 6 else ''}")
    groups: dict[str, dict[str, ChannelInfo]] = {}
    order: list[str] = []
    for c in pool:
        parsed = _axis_and_location(c.title) or _axis_and_location(c.id)
        if parsed is None:
            continue
        axis, loc = parsed
        g = groups.setdefault(loc, {})
        if loc not in order:
            order.append(loc)
        g.setdefault(axis, c)
    full = [loc for loc in order if len(groups[loc]) == 3]
    basis = "titles"
    triples: list[list[ChannelInfo]] = [[groups[loc][a] for a in "xyz"] for loc in full]
    if len(triples) < len(names):
        numeric = sorted((c for c in pool if c.id.strip().isdigit()), key=lambda c: int(c.id))
        if len(numeric) >= 3 * len(names):
            basis = "numeric ids"
            triples = [numeric[3 * i:3 * i + 3] for i in range(len(names))]
        elif len(pool) >= 3 * len(names) and len(triples) == 0:
            basis = "channel order"
            triples = [pool[3 * i:3 * i + 3] for i in range(len(names))]
            notes.append("no axis in the titles or ids: the channels are taken three at a time "
                         "in file order as x, y, z; check every row")
        else:
            # partial: what the titles gave, then whatever is left in order
            used = {c.id for t in triples for c in t}
            rest = [c for c in pool if c.id not in used]
            while len(triples) < len(names) and len(rest) >= 3:
                triples.append(rest[:3])
                rest = rest[3:]
    out: dict[str, dict[str, list]] = {}
    missing: list[str] = []
    for i, nm in enumerate(names):
        if i < len(triples):
            t = triples[i]
            out[nm] = {"channels": [c.id for c in t], "polarity": [1, 1, 1],
                       "units": [acceleration_unit(c.units) or c.units for c in t],
                       "titles": [c.title for c in t]}
        else:
            missing += [f"{nm}_{a}" for a in "xyz"]
    if len(full) > len(names):
        notes.append(f"{len(full)} triaxial locations found in the titles; the first "
                     f"{len(names)} are used ({', '.join(full[:len(names)])})")
    return MappingSuggestion(accelerometers=out, basis=basis, missing=missing, notes=notes)


def apply_mapping(vehicle: VehicleConfig, mapping: Mapping[str, Mapping[str, Any]], *,
                  name: str | None = None) -> VehicleConfig:
    """``vehicle`` with each named accelerometer's ``channels``, ``polarity`` and ``units``
    replaced; validated again (a channel used twice is a ConfigError naming it)."""
    data = vehicle.model_dump(mode="json")
    for acc_name, m in mapping.items():
        if acc_name not in data["accelerometers"]:
            raise ConfigError(f"mapping: vehicle {vehicle.name or '(unnamed)'!r} has no "
                              f"accelerometer {acc_name!r} (have "
                              f"{', '.join(data['accelerometers'])})")
        a = data["accelerometers"][acc_name]
        for key in ("channels", "polarity", "units"):
            if key in m and m[key] is not None:
                a[key] = list(m[key])
        if a.get("units"):
            bad = [u for u in a["units"] if acceleration_unit(str(u)) is None]
            if bad:
                raise ConfigError(f"mapping: accelerometers.{acc_name}.units {bad[0]!r} is not "
                                  "an acceleration unit (g, m/s^2, mm/s^2)")
            a["units"] = [acceleration_unit(str(u)) for u in a["units"]]
    if name is not None:
        data["name"] = name
    from vmast.config import load_vehicle

    return load_vehicle(data, name=f"vehicle {data.get('name') or ''!r} with the new mapping")
