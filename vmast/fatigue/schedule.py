"""Duty-cycle schedules and damage-equivalent loads (DEL).

A schedule says how often each event occurs in the target life — GlyphWorks' duty cycle,
Adams' load-case repeats: events × repeats. From the loads of every event
(``<event>_loads.rsp`` as ``vmast shake`` writes them) and one set of
:class:`~vmast.fatigue.FatigueSettings`, :func:`schedule_damage` gives per channel

* the schedule pseudo-damage ``D`` (``combine = "sum"``: ``D = Σ_e r_e · D_e``, ``D_e`` the
  pseudo-damage of one pass of event ``e``; ``combine = "concatenate"``: the rainflow count of
  the histories joined end to end, see :func:`schedule_damage`);
* the damage-equivalent load ``DEL = ref · (D / N_eq)^(1/k)`` [units of the channel] — the
  constant range (amplitude with ``measure = "amplitude"``) that does the same damage in
  ``N_eq`` cycles (:func:`damage_equivalent_load`);
* each event's share of ``D`` [%].

Conventions and the combine rules: ``docs/fatigue.md`` ("Duty-cycle schedules").
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from vmast.config._base import Finite, StrictModel, load_model, read_toml, source_label
from vmast.errors import ConfigError, InputError
from vmast.fatigue._counting import _as_signal, rainflow
from vmast.fatigue.damage import damage_of_cycles
from vmast.fatigue.settings import FatigueSettings, as_settings

__all__ = ["ScheduleEvent", "Schedule", "ScheduleResult", "ChannelScheduleDamage",
           "COMBINES", "load_schedule", "damage_equivalent_load", "schedule_damage",
           "schedule_ratios"]

COMBINES = ("sum", "concatenate")
KIND = "schedule"


def _not_bool(v: Any) -> Any:
    if isinstance(v, bool):
        raise ValueError(f"must be a number, got {v!r}")
    return v


class ScheduleEvent(StrictModel):
    """One line of a duty cycle: an event and how often it occurs in the target life."""

    event: str = Field(description="event name (CLI: the <event> of <event>_loads.rsp; "
                       "service: the event's name or id)")
    repeats: Finite = Field(description="occurrences in the target life, > 0, may be "
                            "fractional (integer with combine = 'concatenate') [-]")

    @field_validator("event")
    @classmethod
    def _event(cls, v: str) -> str:
        if not v.strip():
            raise ValueError("event name must not be empty")
        return v

    @field_validator("repeats", mode="before")
    @classmethod
    def _repeats_number(cls, v: Any) -> Any:
        return _not_bool(v)

    @field_validator("repeats")
    @classmethod
    def _repeats(cls, v: float) -> float:
        if not v > 0.0:
            raise ValueError(f"repeats must be > 0, got {v!r}")
        return v


class Schedule(StrictModel):
    """A duty-cycle schedule (``schedule.toml``).

    ``name`` names it; ``equivalent_cycles`` is ``N_eq`` of the damage-equivalent load
    (default 1e6); ``combine`` is ``"sum"`` (default: ``D = Σ r_e · D_e``) or
    ``"concatenate"`` (rainflow of the histories joined end to end, integer repeats);
    ``events`` lists each event once with its ``repeats``.
    """

    name: str
    equivalent_cycles: Finite = Field(1.0e6, description="N_eq of the damage-equivalent "
                                      "load, > 0 [cycles]")
    combine: Literal["sum", "concatenate"] = "sum"
    events: list[ScheduleEvent]

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        if not v.strip():
            raise ValueError("schedule name must not be empty")
        return v

    @field_validator("equivalent_cycles", mode="before")
    @classmethod
    def _neq_number(cls, v: Any) -> Any:
        return _not_bool(v)

    @field_validator("equivalent_cycles")
    @classmethod
    def _neq(cls, v: float) -> float:
        if not v > 0.0:
            raise ValueError(f"equivalent_cycles (N_eq) must be > 0, got {v!r}")
        return v

    @field_validator("events")
    @classmethod
    def _events(cls, v: list[ScheduleEvent]) -> list[ScheduleEvent]:
        if not v:
            raise ValueError("a schedule must list at least one event ([[events]] with "
                             "event and repeats)")
        seen: dict[str, int] = {}
        for i, e in enumerate(v):
            if e.event in seen:
                raise ValueError(f"event {e.event!r} is listed twice (events[{seen[e.event]}] "
                                 f"and events[{i}]); give it once with the total repeats")
            seen[e.event] = i
        return v

    @model_validator(mode="after")
    def _integer_repeats(self) -> Schedule:
        if self.combine == "concatenate":
            for i, e in enumerate(self.events):
                if e.repeats != math.floor(e.repeats):
                    raise ValueError(
                        f"events[{i}].repeats = {e.repeats!r} (event {e.event!r}): combine = "
                        "'concatenate' joins whole histories, so repeats must be whole "
                        "numbers (use combine = 'sum' for fractional repeats)")
        return self

    @property
    def event_names(self) -> list[str]:
        """The events in schedule order."""
        return [e.event for e in self.events]

    @property
    def repeats(self) -> dict[str, float]:
        """``{event: repeats}`` in schedule order."""
        return {e.event: e.repeats for e in self.events}

    @property
    def total_repeats(self) -> float:
        return float(sum(e.repeats for e in self.events))


def load_schedule(source: str | Path | dict[str, Any] | None = None, *,
                  text: str | None = None, name: str | None = None) -> Schedule:
    """Read and validate a schedule: a path, TOML ``text`` or an already parsed dict.

    Parameters
    ----------
    source : path or dict, optional
        The schedule file, or its parsed content (the API's JSON form). May be omitted
        when ``text`` is given.
    text : str, optional
        TOML text to parse instead of reading ``source``.
    name : str, optional
        What to call the source in messages (default: the path, or ``<schedule>``).

    Returns
    -------
    Schedule
        Frozen; ``.source`` names what it was read from.

    Raises
    ------
    ConfigError
        Naming the file, the key and the value: unknown keys, an empty event list, a
        duplicate event, ``repeats`` <= 0 or non-finite, ``equivalent_cycles`` <= 0,
        fractional repeats with ``combine = "concatenate"``.

    Examples
    --------
    >>> s = load_schedule(text='name = "lab"\\n[[events]]\\nevent = "a"\\nrepeats = 2.5\\n')
    >>> s.repeats, s.equivalent_cycles
    ({'a': 2.5}, 1000000.0)
    """
    label = source_label(source, kind=KIND, name=name)
    if source is None:
        if text is None:
            raise ConfigError("load_schedule needs a file, a dict or text=")
        data = read_toml(label, kind=KIND, text=text, label=label)
        return load_model(Schedule, data, kind=KIND, name=label)
    return load_model(Schedule, source, kind=KIND, text=text, name=label)


def damage_equivalent_load(damage: float, *, k: float, ref: float = 1.0,
                           equivalent_cycles: float = 1.0e6) -> float:
    """The damage-equivalent load ``DEL = ref · (D / N_eq)^(1/k)``.

    The constant range (or amplitude, when ``damage`` was computed with
    ``measure = "amplitude"``) that gives the pseudo-damage ``damage`` in
    ``equivalent_cycles`` full cycles: ``N_eq · (DEL / ref)^k = D``.

    Parameters
    ----------
    damage : float [-]
        Pseudo-damage ``Σ n (S / ref)^k``, >= 0.
    k : float [-]
        S–N exponent it was computed with, > 0.
    ref : float, optional [units of the channel]
        Reference it was computed with, > 0. Default 1.
    equivalent_cycles : float, optional [cycles]
        ``N_eq``, > 0. Default 1e6.

    Returns
    -------
    float [units of the channel]
        0 for zero damage.

    Examples
    --------
    A sine of range 200 N counted 1000 times, k = 5:

    >>> d = 1000 * 200.0 ** 5
    >>> round(damage_equivalent_load(d, k=5, equivalent_cycles=1e6), 6)
    50.237729
    """
    s = FatigueSettings(k=k, ref=ref)
    try:
        d = float(damage)
        n_eq = float(equivalent_cycles)
    except (TypeError, ValueError):
        raise InputError(f"damage_equivalent_load: damage and equivalent_cycles must be "
                         f"numbers, got {damage!r}, {equivalent_cycles!r}") from None
    if not math.isfinite(d) or d < 0.0:
        raise InputError(f"damage_equivalent_load: damage must be finite and >= 0, got {damage!r}")
    if not math.isfinite(n_eq) or n_eq <= 0.0:
        raise InputError(f"damage_equivalent_load: equivalent_cycles (N_eq) must be > 0, "
                         f"got {equivalent_cycles!r}")
    if d == 0.0:
        return 0.0
    return s.ref * (d / n_eq) ** (1.0 / s.k)


@dataclass(frozen=True)
class ChannelScheduleDamage:
    """The schedule numbers of one channel.

    Attributes
    ----------
    channel, units : str
    damage : float [-]
        Schedule pseudo-damage ``D``.
    equivalent_load : float [units]
        ``DEL = ref · (D / N_eq)^(1/k)`` (a range, or an amplitude with
        ``measure = "amplitude"``).
    event_damage : dict[str, float] [-]
        ``D_e``: pseudo-damage of one pass of each event.
    shares : dict[str, float | None] [%]
        Each event's share ``100 · r_e D_e / Σ r_e D_e`` (sums to 100); ``None`` when the
        channel has no damage at all.
    interaction : float [-]
        ``combine = "concatenate"`` only: ``D − Σ r_e D_e``, the damage of the cycles
        that span events (0 for ``"sum"``).
    """

    channel: str
    units: str
    damage: float
    equivalent_load: float
    event_damage: dict[str, float]
    shares: dict[str, float | None]
    interaction: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"damage": self.damage, "del": self.equivalent_load, "units": self.units,
                "shares": dict(self.shares), "events": dict(self.event_damage),
                "interaction": self.interaction}


@dataclass(frozen=True)
class ScheduleResult:
    """What :func:`schedule_damage` returns.

    Attributes
    ----------
    schedule : Schedule
    settings : FatigueSettings
        The one set of settings every event was counted with.
    channels : dict[str, ChannelScheduleDamage]
        In channel order.
    """

    schedule: Schedule
    settings: FatigueSettings
    channels: dict[str, ChannelScheduleDamage] = field(default_factory=dict)

    @property
    def equivalent_cycles(self) -> float:
        """``N_eq`` [cycles]."""
        return float(self.schedule.equivalent_cycles)

    @property
    def names(self) -> list[str]:
        return list(self.channels)

    def __getitem__(self, channel: str) -> ChannelScheduleDamage:
        try:
            return self.channels[channel]
        except KeyError:
            raise InputError(f"schedule {self.schedule.name!r}: no channel {channel!r}; "
                             f"available: {', '.join(self.channels) or 'none'}") from None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able ``{"schedule", "settings", "equivalent_cycles", "channels": {name:
        {"damage", "del", "units", "shares", "events", "interaction"}}}``."""
        return {"schedule": self.schedule.model_dump(mode="json"),
                "settings": self.settings.to_dict(),
                "equivalent_cycles": self.equivalent_cycles,
                "channels": {k: v.to_dict() for k, v in self.channels.items()}}


def _event_loads(loads: Mapping[str, Any], schedule: Schedule) -> list[tuple[str, Any]]:
    if not isinstance(loads, Mapping):
        raise InputError(f"schedule_damage: loads must map event name -> ChannelSet, got "
                         f"{type(loads).__name__}")
    out = []
    for i, ev in enumerate(schedule.events):
        if ev.event not in loads:
            raise InputError(
                f"schedule {schedule.name!r}: events[{i}].event = {ev.event!r} has no loads; "
                f"loads are given for {', '.join(map(repr, loads)) or 'no event'}")
        out.append((ev.event, loads[ev.event]))
    return out


def _channel_names(ev_loads: list[tuple[str, Any]], channels: Sequence[str] | None,
                   schedule: Schedule) -> list[str]:
    if channels is None:
        first_event, first = ev_loads[0]
        names = list(first.names)
        if not names:
            raise InputError(f"schedule {schedule.name!r}: the loads of event "
                             f"{first_event!r} hold no channels")
    else:
        if isinstance(channels, str):
            channels = [channels]
        names = list(channels)
        if not names:
            raise InputError(f"schedule {schedule.name!r}: channels is empty")
        dup = sorted({c for c in names if names.count(c) > 1})
        if dup:
            raise InputError(f"schedule {schedule.name!r}: channel(s) "
                             f"{', '.join(map(repr, dup))} given twice")
    for event, cs in ev_loads:
        missing = [c for c in names if c not in cs]
        if missing:
            where = cs.name or f"event {event!r}"
            raise InputError(
                f"{where}: no channel {', '.join(map(repr, missing))} (event {event!r} of "
                f"schedule {schedule.name!r}); available: {', '.join(map(repr, cs.names))}")
    return names


def _signal(ch, event: str) -> np.ndarray:
    src = ch.meta.get("source") if isinstance(getattr(ch, "meta", None), dict) else None
    where = f"{src}: channel {ch.name!r}" if src else f"event {event!r}: channel {ch.name!r}"
    arr, _ = _as_signal(ch.data, where)
    return arr


def _damage(x: np.ndarray, s: FatigueSettings, *, residue: str) -> float:
    return damage_of_cycles(rainflow(x, residue=residue, gate=s.gate), k=s.k, ref=s.ref,
                            measure=s.measure)


def _checked(d: float, what: str, s: FatigueSettings) -> float:
    if not math.isfinite(d):
        raise ConfigError(f"{what}: the schedule pseudo-damage overflows (k={s.k:g}, "
                          f"ref={s.ref:g}): use a larger ref, e.g. of the order of the "
                          "largest range")
    return d


def schedule_damage(loads: Mapping[str, Any], schedule: Schedule,
                    settings: FatigueSettings | dict | None = None, *,
                    channels: Sequence[str] | None = None) -> ScheduleResult:
    """Schedule damage, damage-equivalent load and per-event shares per channel.

    Parameters
    ----------
    loads : mapping of str to ChannelSet
        Event name → that event's loads (e.g. ``ShakeResult.loads``, or
        ``read_timeseries("lap_cpg010_loads.rsp")``) [N, N·mm, mm, …]. Every event of the
        schedule must be there; others are ignored.
    schedule : Schedule
        From :func:`load_schedule`.
    settings : FatigueSettings or dict, optional
        ``k, ref, measure, residue, gate`` — the same for every event. Default
        ``FatigueSettings()``.
    channels : sequence of str, optional
        Channels to evaluate (default: every channel of the schedule's first event);
        each must be in every event's loads.

    Returns
    -------
    ScheduleResult
        ``.channels[name]``: ``damage`` ``D``, ``equivalent_load`` (DEL) [units of the
        channel], ``event_damage`` ``D_e``, ``shares`` [%]; ``.to_dict()`` is the JSON form.

    Notes
    -----
    ``combine = "sum"``: ``D = Σ_e r_e · D_e`` with ``D_e`` the pseudo-damage of one pass of
    event ``e`` under ``settings`` (residue rule included, once per pass).

    ``combine = "concatenate"``: ``D`` is the rainflow count of the history
    ``E_1^{r_1} E_2^{r_2} … E_n^{r_n}`` (each event's history repeated ``r_e`` times, the
    events in schedule order, joined end to end), computed without building it as
    ``D = D_rule(E_1 E_2 … E_n) + Σ_e (r_e − 1) · D_loop(E_e)``: one pass of every event
    joined end to end, counted under the residue rule (so the residue is counted once), plus
    for every further repeat the closed-loop count of the event (ASTM E1049-85 §5.4.5,
    ``residue = "repeat"``, same gate). That equals the count of the literally repeated and
    joined history (tested to 1e-9). Shares are then those of ``r_e · D_e``, and
    ``interaction = D − Σ r_e D_e`` is the damage of the cycles spanning events.

    Raises
    ------
    InputError
        An event of the schedule without loads, a channel missing from an event's loads,
        different units of one channel in two events, non-finite samples.
    ConfigError
        Bad settings, or a damage that overflows float64.
    """
    if not isinstance(schedule, Schedule):
        raise InputError(f"schedule_damage: schedule must be a Schedule (load_schedule), "
                         f"got {type(schedule).__name__}")
    s = as_settings(settings)
    ev_loads = _event_loads(loads, schedule)
    names = _channel_names(ev_loads, channels, schedule)
    reps = schedule.repeats
    n_eq = float(schedule.equivalent_cycles)
    out: dict[str, ChannelScheduleDamage] = {}
    for name in names:
        units = None
        units_event = ""
        signals: list[tuple[str, np.ndarray]] = []
        for event, cs in ev_loads:
            ch = cs[name]
            if units is None:
                units, units_event = ch.units, event
            elif ch.units != units:
                raise InputError(
                    f"channel {name!r} is in {ch.units!r} in event {event!r} but in "
                    f"{units!r} in event {units_event!r}: one channel must have one unit "
                    "across the schedule")
            signals.append((event, _signal(ch, event)))
        ev_d = {event: _damage(x, s, residue=s.residue) for event, x in signals}
        contrib = {event: reps[event] * d for event, d in ev_d.items()}
        summed = _checked(math.fsum(contrib.values()), f"channel {name!r}", s)
        if schedule.combine == "sum":
            total = summed
        else:
            joined = np.concatenate([x for _, x in signals])
            total = _damage(joined, s, residue=s.residue)
            total += math.fsum((reps[event] - 1.0) * _damage(x, s, residue="repeat")
                               for event, x in signals if reps[event] > 1.0)
            total = _checked(total, f"channel {name!r}", s)
        shares: dict[str, float | None] = (
            {event: 100.0 * c / summed for event, c in contrib.items()} if summed > 0.0
            else dict.fromkeys(contrib))
        out[name] = ChannelScheduleDamage(
            channel=name, units=units or "", damage=total,
            equivalent_load=damage_equivalent_load(total, k=s.k, ref=s.ref,
                                                   equivalent_cycles=n_eq),
            event_damage=ev_d, shares=shares,
            interaction=0.0 if schedule.combine == "sum" else total - summed)
    return ScheduleResult(schedule=schedule, settings=s, channels=out)


def _ratio(a: float, b: float) -> float | None:
    return a / b if b != 0.0 else None


def schedule_ratios(result: ScheduleResult | dict, baseline: ScheduleResult | dict) -> dict:
    """Per-channel ratios ``result / baseline`` of DEL and damage (two designs under the
    same schedule and settings).

    Parameters
    ----------
    result, baseline : ScheduleResult or its ``to_dict()``

    Returns
    -------
    dict
        ``{channel: {"del": DEL ratio, "damage": D ratio}}`` for the channels both hold
        (``None`` where the baseline's value is 0). Note ``damage ratio = del ratio^k``.

    Raises
    ------
    InputError
        When the two were computed with different settings or ``N_eq`` — such numbers are
        never divided by each other.
    """
    a = result.to_dict() if isinstance(result, ScheduleResult) else result
    b = baseline.to_dict() if isinstance(baseline, ScheduleResult) else baseline
    if a.get("settings") != b.get("settings"):
        raise InputError(f"schedule results with different fatigue settings are not "
                         f"compared: {a.get('settings')} vs {b.get('settings')}")
    na = a.get("equivalent_cycles", (a.get("schedule") or {}).get("equivalent_cycles"))
    nb = b.get("equivalent_cycles", (b.get("schedule") or {}).get("equivalent_cycles"))
    if na != nb:
        raise InputError(f"schedule results with different N_eq are not compared: {na} vs {nb}")
    out = {}
    for ch, ra in a["channels"].items():
        rb = b["channels"].get(ch)
        if rb is None:
            continue
        out[ch] = {"del": _ratio(ra["del"], rb["del"]),
                   "damage": _ratio(ra["damage"], rb["damage"])}
    return out
