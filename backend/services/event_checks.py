"""Event checks for the service: status against the stored vehicles, quality flags, and
channel maps saved as new vehicle versions.

The status (``ready`` / ``needs mapping`` / ``not accelerations`` / ``drive file`` /
``cannot run``, ``vmast.quality.readiness``) depends on which vehicle setups exist, so it is
computed when events are listed, from the channel rows (no samples read). Quality flags
(``vmast.quality.faults``) need the samples: they are computed at upload, kept in the
channels' ``meta["quality"]``, and computed on demand for events stored before.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Event, Setup
from backend.settings import Settings
from vmast.errors import ConfigError, InputError
from vmast.io.channel import Channel

__all__ = ["vehicle_configs", "event_statuses", "status_of", "channel_quality",
           "event_quality", "mapping_proposal", "save_mapping", "vehicle_label",
           "runnable_problems"]


def vehicle_label(row: Setup) -> str:
    """``"vehicle #3 'PF 2.4 FWD' v2"`` — how messages name a stored vehicle."""
    return f"vehicle #{row.id} {row.name!r}" + (f" v{row.version}" if row.version > 1 else "")


@functools.lru_cache(maxsize=2048)
def _vehicle_config(label: str, toml: str) -> Any:
    """``load_vehicle(label, text=toml)``, kept per process: the configurations are frozen
    models, and every upload and event list checks the events against every stored vehicle
    (0.4 ms a parse: 75 ms a request with 200 vehicle versions). A TOML that does not load
    raises each time (nothing is kept)."""
    from vmast.config import load_vehicle

    return load_vehicle(label, text=toml)


def vehicle_configs(s: Session) -> dict[int, tuple[Setup, Any]]:
    """Every stored vehicle setup that loads: {id: (row, VehicleConfig)}."""
    out = {}
    for row in s.scalars(select(Setup).where(Setup.kind == "vehicle").order_by(Setup.id)):
        try:
            out[row.id] = (row, _vehicle_config(f"vehicle {row.id}", row.toml))
        except (ConfigError, InputError):
            continue
    return out


def _infos(ev: Event) -> list[dict[str, Any]]:
    return [{"id": c.name, "title": c.title, "units": c.units, "rate_hz": c.rate_hz,
             "samples": c.samples} for c in ev.channels]


class _Vehicles:
    """The stored vehicles as :func:`status_of` checks events against them: by label, the
    label's id, and the vehicles' problems per channel layout (kept across the events of one
    listing, :func:`event_statuses`: events from one logger set-up are checked against each
    vehicle once)."""

    def __init__(self, vehicles: dict[int, tuple[Setup, Any]]) -> None:
        self.ids: dict[str, int] = {}
        self.configs: dict[str, Any] = {}
        for vid, (row, cfg) in vehicles.items():
            label = vehicle_label(row)
            self.ids[label] = vid
            self.configs[label] = cfg
        self.problems: dict = {}


def _status(ev: Event, vs: _Vehicles) -> dict[str, Any]:
    from vmast.quality.readiness import event_readiness

    st = event_readiness(_infos(ev), vs.configs, problems_cache=vs.problems)
    d = st.to_dict()
    d["vehicle_ids"] = [vs.ids[v] for v in st.vehicles]
    d.pop("vehicles")
    return d


def status_of(ev: Event, vehicles: dict[int, tuple[Setup, Any]]) -> dict[str, Any]:
    """``{"status", "reasons", "vehicle_ids", "acceleration_channels"}`` of one event."""
    return _status(ev, _Vehicles(vehicles))


def event_statuses(s: Session, events: Iterable[Event]) -> dict[int, dict[str, Any]]:
    vehicles = _Vehicles(vehicle_configs(s))
    return {ev.id: _status(ev, vehicles) for ev in events}


def channel_quality(channels: list[Channel]) -> list[dict[str, Any]]:
    """Quality flags of freshly parsed channels (for ``meta["quality"]`` at upload)."""
    from vmast.quality import check_channels

    return [f.to_dict() for f in check_channels(channels).flags]


def event_quality(settings: Settings, s: Session, ev: Event) -> dict[str, Any]:
    """The event's quality flags: stored at upload, else computed now (and stored)."""
    stored = [c.meta.get("quality") for c in ev.channels]
    if all(isinstance(q, list) for q in stored):
        flags = [f for q in stored for f in q]
    else:
        from backend.services.jobs import load_event_channelset
        from vmast.quality import check_key

        cs = load_event_channelset(settings, s, ev)
        flags = channel_quality(list(cs.channels))
        for c in ev.channels:
            c.meta = {**(c.meta or {}), "quality": [f for f in flags if f["channel"] == c.name],
                      "quality_key": check_key()}
        s.flush()
    flags.sort(key=lambda f: (f["start_s"], f["channel"]))
    counts: dict[str, int] = {}
    for f in flags:
        counts[f["kind"]] = counts.get(f["kind"], 0) + 1
    return {"event_id": ev.id, "flags": flags, "counts": counts,
            "duration_s": ev.duration_s}


def mapping_proposal(s: Session, ev: Event, vehicle: Setup | None) -> dict[str, Any]:
    """The event's channels, its status, the suggested map and the vehicle's current one."""
    from vmast.config import load_vehicle
    from vmast.quality.readiness import acceleration_unit, suggest_mapping, vehicle_problems

    infos = _infos(ev)
    names = ("A", "B", "C")
    current = None
    problems: list[str] = []
    if vehicle is not None:
        cfg = load_vehicle(f"vehicle {vehicle.id}", text=vehicle.toml)
        names = tuple(cfg.accelerometers)
        current = {k: {"channels": list(a.channels), "polarity": list(a.polarity),
                       "units": list(a.units or (cfg.input.acceleration_units,) * 3)}
                   for k, a in cfg.accelerometers.items()}
        problems = vehicle_problems(infos, cfg)
    sug = suggest_mapping(infos, accelerometers=names)
    return {
        "event_id": ev.id, "vehicle_id": vehicle.id if vehicle else None,
        "channels": [{**c, "acceleration": acceleration_unit(c["units"]) is not None,
                      "acceleration_units": acceleration_unit(c["units"])} for c in infos],
        "accelerometers": list(names), "suggestion": sug.to_dict(), "current": current,
        "current_problems": problems,
        "status": status_of(ev, vehicle_configs(s)),
    }


def save_mapping(s: Session, ev: Event, vehicle: Setup, accelerometers: dict[str, Any], *,
                 name: str | None = None) -> Setup:
    """Store ``vehicle`` with the given channel map as its new version; refuse a map that
    names channels the event does not have or that are not accelerations."""
    from backend.services.setups import create_setup
    from vmast.config import dump_toml, load_vehicle
    from vmast.quality.readiness import apply_mapping, vehicle_problems

    cfg = load_vehicle(f"vehicle {vehicle.id}", text=vehicle.toml)
    mapped = apply_mapping(cfg, accelerometers, name=name or cfg.name or vehicle.name)
    probs = vehicle_problems(_infos(ev), mapped)
    if probs:
        raise InputError(f"event {ev.id} ({ev.name!r}): the channel map does not fit: "
                         + "; ".join(probs))
    return create_setup(s, "vehicle", dump_toml(mapped), name=name, parent=vehicle)


def runnable_problems(s: Session, events: list[Event], vehicle: Setup | None
                      ) -> list[str]:
    """One line per event that cannot make a drive file with ``vehicle``: its reason."""
    from vmast.config import load_vehicle
    from vmast.quality.readiness import event_readiness, vehicle_problems

    if vehicle is None:
        return []
    cfg = load_vehicle(f"vehicle {vehicle.id}", text=vehicle.toml)
    out = []
    for ev in events:
        infos = _infos(ev)
        st = event_readiness(infos, {vehicle_label(vehicle): cfg})
        if st.status in ("not accelerations", "cannot run", "drive file"):
            out.append(f"event {ev.id} ({ev.name!r}): {st.status}: {st.reasons[0]}")
            continue
        probs = vehicle_problems(infos, cfg)
        if probs:
            out.append(f"event {ev.id} ({ev.name!r}): needs mapping: " + "; ".join(probs))
    return out
