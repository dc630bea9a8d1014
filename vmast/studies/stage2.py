"""Stage 2 in-process (the command line): damage-equivalent loads of the schedule for every
design that passed stage 1.

The drive file of each event of the schedule is computed once (first use) and kept; every
design is then shaken over every event and :func:`vmast.fatigue.schedule_damage` combines the
loads. The service runs the same stage as ordinary jobs of one batch through its workers
(``backend/services/studies.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from vmast.config import check_compatible, load_params, load_vehicle
from vmast.config.powertrain import PowertrainConfig
from vmast.errors import ConfigError, InputError, VmastError
from vmast.io.channel import ChannelSet
from vmast.studies.spec import StudySpec
from vmast.studies.study import Design

__all__ = ["LocalDelEvaluator", "local_evaluator", "del_channels", "apply_dels"]

Progress = Callable[[float, str], None]


def del_channels(spec: StudySpec) -> list[str]:
    """The load channels of the study's DEL objectives, in objective order, once each."""
    out: list[str] = []
    for o in spec.objectives:
        if o.kind == "del" and o.channel not in out:
            assert o.channel is not None
            out.append(o.channel)
    return out


def apply_dels(spec: StudySpec, design: Design, schedule_result) -> None:
    """Set the design's DEL objectives and ``dels`` from a :class:`ScheduleResult`."""
    chans = del_channels(spec)
    design.dels = {c: schedule_result[c].to_dict() for c in chans}
    for k, o in enumerate(spec.objectives):
        if o.kind == "del":
            design.objectives[k] = float(schedule_result[o.channel].equivalent_load)


class LocalDelEvaluator:
    """Drive files once per event, then shaking + schedule damage per design, in-process."""

    def __init__(self, spec: StudySpec, schedule, vehicle, events: dict[str, Any],
                 params=None, *, study_label: str = "study"):
        self.spec = spec
        self.schedule = schedule
        self.vehicle = vehicle
        self.events = events  # name -> EventSource (or a ChannelSet)
        self.params = params
        self.study_label = study_label
        self.drives: dict[str, ChannelSet] = {}
        self.event_data: dict[str, ChannelSet] = {}
        self.drive_computations = 0

    def _drive(self, name: str) -> ChannelSet:
        if name not in self.drives:
            from vmast.drivefile import make_drive_file
            from vmast.io import read_event

            src = self.events[name]
            ev = src if isinstance(src, ChannelSet) else read_event(src)
            self.event_data[name] = ev
            self.drives[name] = make_drive_file(ev, self.vehicle, self.params).drive
            self.drive_computations += 1
        return self.drives[name]

    def __call__(self, designs: list[Design], powertrains: list[PowertrainConfig],
                 progress: Progress) -> None:
        from vmast.fatigue import schedule_damage
        from vmast.shaking import half_shaft_torque, shake

        names = self.schedule.event_names
        chans = del_channels(self.spec)
        sh = self.spec.shaking
        n_new = sum(n not in self.drives for n in names)
        total = n_new + len(designs) * len(names)
        done = 0
        for n in names:
            if n not in self.drives:
                progress(done / total, f"drive file {n}")
                self._drive(n)
                done += 1
        for d, pt in zip(designs, powertrains, strict=True):
            loads: dict[str, ChannelSet] = {}
            try:
                for n in names:
                    who = "baseline" if d.index < 0 else f"design {d.index}"
                    progress(done / total, f"{who}: shaking {n}")
                    torque = half_shaft_torque(self.event_data[n], pt)
                    res = shake(self.drives[n], pt, method=sh.method, init=sh.init,
                                torque=torque)
                    loads[n] = res.loads.select([c for c in chans if c in res.loads]
                                                or res.loads.names)
                    done += 1
                sres = schedule_damage(loads, self.schedule, self.spec.fatigue.model_dump(),
                                       channels=chans)
                apply_dels(self.spec, d, sres)
            except VmastError as e:
                d.error = f"stage 2: {e}"
                done = min(total, done + (len(names) - len(loads)))
        progress(1.0, "stage 2 done")


def local_evaluator(spec: StudySpec, *, schedule: str | None, vehicle: str | None,
                    events: str | None, params: str | None = None,
                    study_label: str = "study", powertrain: PowertrainConfig | None = None
                    ) -> LocalDelEvaluator:
    """The CLI's stage 2 from the ``--schedule``, ``--vehicle``, ``--events`` options."""
    from vmast.fatigue import load_schedule
    from vmast.io import discover_events

    k = next(i for i, o in enumerate(spec.objectives) if o.kind == "del")
    missing = [opt for opt, v in (("--schedule S.toml", schedule), ("--vehicle V.toml", vehicle),
                                  ("--events DIR", events)) if not v]
    if missing:
        raise ConfigError(f"{study_label}: objectives[{k}].kind = \"del\" needs a schedule, a "
                          f"vehicle and events: give {', '.join(missing)}")
    assert schedule and vehicle and events
    sched = load_schedule(schedule)
    veh = load_vehicle(vehicle)
    prm = load_params(params, preset=spec.shaking.preset) if params or spec.shaking.preset \
        else None
    if not Path(events).is_dir():
        raise InputError(f"--events {events}: not a folder of events")
    found = {e.name: e for e in discover_events(events)}
    lack = [f"events[{i}].event = {e.event!r}" for i, e in enumerate(sched.events)
            if e.event not in found]
    if lack:
        raise InputError(f"--events {events}: no event for {'; '.join(lack)} of schedule "
                         f"{schedule}; the folder has {', '.join(sorted(found)) or 'no events'}")
    if powertrain is not None:
        check_compatible(veh, powertrain)
    return LocalDelEvaluator(spec, sched, veh, {n: found[n] for n in sched.event_names}, prm,
                             study_label=study_label)


