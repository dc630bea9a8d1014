"""Paired design comparison: jobs paired by event, a duty-cycle schedule over the events.

``GET /api/compare?batch_id=…&schedule_id=…&baseline_design=…`` (or ``job_ids=…`` with either
of the other two) answers the question a durability engineer signs off on: how much does a
design change the damage of each event, and the damage-equivalent load over the target life?

* Jobs are grouped by **vehicle** and **parameter set** (the resolved drive-file parameters,
  :mod:`backend.services.parameter_sets`); numbers of different groups are never divided by
  each other. Within a group each **design** (a powertrain setup, by id: a design and its
  version) is a column.
* **Per event**: for every design the pseudo-damage of one pass per mount-force channel, and
  its ratio to the baseline design *on that same event* (damage and DEL ratio,
  ``DEL ratio = damage ratio^(1/k)``).
* **Schedule**: per design :func:`vmast.fatigue.schedule_damage` over the schedule's events
  (damage, DEL with ``N_eq``, per-event shares) and the ratios to the baseline's schedule.
  Without ``schedule_id`` the schedule is "each event once" (repeats 1, ``N_eq`` 1e6).

The fatigue settings are the same for every job (the request's, else the first job's).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Event, Job, Setup
from backend.services.jobs import load_result_group
from backend.services.parameter_sets import parameter_set_of_job, setup_label
from backend.services.pipeline import FatigueOptions, fatigue_settings
from backend.services.results import NotReady, result_row
from backend.settings import Settings
from backend.storage import jsonable
from vmast.errors import InputError

__all__ = ["paired_compare", "get_schedule", "IMPLIED_SCHEDULE_NAME"]

IMPLIED_SCHEDULE_NAME = "each event once"


def get_schedule(s: Session, schedule_id: int) -> Setup:
    row = s.get(Setup, schedule_id)
    if row is None or row.kind != "schedule":
        raise LookupError(f"schedule {schedule_id} does not exist")
    return row


def _collect_jobs(s: Session, job_ids: Sequence[int] | None,
                  batch_ids: Sequence[int] | None) -> tuple[list[Job], list[dict]]:
    """Succeeded jobs with loads; the others of a batch are reported as skipped."""
    jobs: list[Job] = []
    skipped: list[dict] = []
    seen: set[int] = set()
    for bid in batch_ids or []:
        rows = list(s.scalars(select(Job).where(Job.batch_id == bid).order_by(Job.id)))
        if not rows:
            raise LookupError(f"batch {bid} does not exist or has no jobs")
        for job in rows:
            if job.id in seen:
                continue
            seen.add(job.id)
            if job.kind == "drivefile":
                skipped.append({"job_id": job.id, "reason": "drive file only: no mount loads"})
            elif job.status != "succeeded":
                skipped.append({"job_id": job.id, "reason": f"job is {job.status}"})
            else:
                jobs.append(job)
    for jid in job_ids or []:
        if jid in seen:
            continue
        seen.add(jid)
        job = s.get(Job, jid)
        if job is None:
            raise LookupError(f"job {jid} does not exist")
        if job.status != "succeeded":
            raise NotReady(f"job {jid} is {job.status}: it has no loads to compare")
        if job.kind == "drivefile":
            raise InputError(f"job {jid} is a drive-file job: it has no mount loads to compare")
        jobs.append(job)
    if not jobs:
        why = ", ".join(f"#{x['job_id']} {x['reason']}" for x in skipped)
        raise InputError("no succeeded job with mount loads to compare"
                         + (f" (skipped: {why})" if skipped else ""))
    return jobs, skipped


def _design(s: Session, job: Job) -> dict[str, Any]:
    pt = s.get(Setup, job.powertrain_id) if job.powertrain_id else None
    if pt is None:
        return {"powertrain_id": None, "design": "no powertrain", "version": None,
                "label": "no powertrain", "root_id": None, "derived_from_id": None}
    return {"powertrain_id": pt.id, "design": pt.name, "version": pt.version,
            "label": f"{pt.name} v{pt.version} (#{pt.id})", "root_id": pt.root_id,
            "derived_from_id": pt.derived_from_id}


def _vehicle(s: Session, job: Job) -> dict[str, Any]:
    v = s.get(Setup, job.vehicle_id) if job.vehicle_id else None
    if v is None:
        return {"vehicle_id": None, "label": "no vehicle (uploaded drive file)"}
    return {"vehicle_id": v.id, "label": setup_label(v)}


def _event(s: Session, job: Job) -> dict[str, Any]:
    ev = s.get(Event, job.event_id) if job.event_id else None
    return {"event_id": job.event_id, "event": ev.name if ev else f"event {job.event_id}"}


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or b == 0.0:
        return None
    return a / b


def _schedule_for_group(schedule_row: Setup | None, events: list[dict[str, Any]]):
    """The schedule and ``{schedule event string: event_id}`` for the group's events."""
    from vmast.fatigue import Schedule, load_schedule

    by_name: dict[str, list[int]] = {}
    for ev in events:
        by_name.setdefault(ev["event"], []).append(ev["event_id"])
    if schedule_row is None:
        names = [ev["event"] if len(by_name[ev["event"]]) == 1 else str(ev["event_id"])
                 for ev in events]
        sched = Schedule(name=IMPLIED_SCHEDULE_NAME,
                         events=[{"event": n, "repeats": 1.0} for n in names])
        return sched, {n: ev["event_id"] for n, ev in zip(names, events, strict=True)}
    sched = load_schedule(f"schedule {schedule_row.id}", text=schedule_row.toml,
                          name=f"schedule {schedule_row.id} ({schedule_row.name})")
    ids = {str(ev["event_id"]) for ev in events}
    mapping: dict[str, int] = {}
    for i, se in enumerate(sched.events):
        hits = by_name.get(se.event, [])
        if len(hits) > 1:
            raise InputError(f"schedule {schedule_row.id} ({schedule_row.name}) events[{i}].event "
                             f"= {se.event!r}: several compared events have that name (ids "
                             f"{', '.join(map(str, hits))}); give the event id instead")
        if hits:
            mapping[se.event] = hits[0]
        elif se.event.lstrip("#") in ids:
            mapping[se.event] = int(se.event.lstrip("#"))
        else:
            have = ", ".join(f"{ev['event']} (id {ev['event_id']})" for ev in events)
            raise InputError(f"schedule {schedule_row.id} ({schedule_row.name}) events[{i}].event "
                             f"= {se.event!r}: no compared job ran an event of that name or id "
                             f"(events: {have})")
    return sched, mapping


def paired_compare(settings: Settings, s: Session, *, job_ids: Sequence[int] | None = None,
                   batch_ids: Sequence[int] | None = None, schedule_id: int | None = None,
                   baseline_design: int | None = None,
                   fatigue: FatigueOptions | None = None) -> dict[str, Any]:
    """The paired comparison (see the module docstring); JSON-able."""
    from vmast.fatigue import pseudo_damage, schedule_damage, schedule_ratios
    from vmast.io import ChannelSet

    if not job_ids and not batch_ids:
        raise InputError("give batch_id or job_ids to compare")
    jobs, skipped = _collect_jobs(s, job_ids, batch_ids)
    schedule_row = get_schedule(s, schedule_id) if schedule_id is not None else None
    fo = fatigue or FatigueOptions.model_validate((jobs[0].options or {}).get("fatigue") or {})
    fs = fatigue_settings(fo)

    info: dict[int, dict[str, Any]] = {}
    for job in jobs:
        info[job.id] = {"job_id": job.id, "batch_id": job.batch_id, "kind": job.kind,
                        "measured_loads": bool((job.options or {}).get("measured_loads")),
                        **_event(s, job), "design": _design(s, job),
                        "vehicle": _vehicle(s, job), "parameter_set": parameter_set_of_job(s, job)}
    designs_all = {i["design"]["powertrain_id"] for i in info.values()}
    if baseline_design is not None and baseline_design not in designs_all:
        have = ", ".join(sorted({i["design"]["label"] for i in info.values()}))
        raise InputError(f"baseline_design = {baseline_design}: none of the compared jobs ran "
                         f"powertrain {baseline_design} (designs: {have})")

    loads_cache: dict[int, ChannelSet] = {}

    def forces(job: Job) -> ChannelSet:
        if job.id not in loads_cache:
            loads = load_result_group(settings, result_row(s, job, "loads"))
            names = [n for n in loads.names if n.startswith("F_")] or loads.names
            loads_cache[job.id] = loads.select(names)
        return loads_cache[job.id]

    # groups: (vehicle, parameter set) -> jobs
    groups: dict[tuple, list[Job]] = {}
    for job in jobs:
        i = info[job.id]
        groups.setdefault((i["vehicle"]["vehicle_id"], i["parameter_set"]["key"]), []).append(job)

    warnings: list[str] = []
    out_groups: list[dict[str, Any]] = []
    columns: list[dict[str, Any]] = []
    channel_units: dict[str, str] = {}
    for gi, ((_veh, _pkey), gjobs) in enumerate(groups.items()):
        first = info[gjobs[0].id]
        designs: list[dict[str, Any]] = []
        events: list[dict[str, Any]] = []
        cell: dict[tuple[int | None, int | None], Job] = {}
        for job in gjobs:
            i = info[job.id]
            d = i["design"]
            if all(x["powertrain_id"] != d["powertrain_id"] for x in designs):
                designs.append(dict(d))
            if all(x["event_id"] != i["event_id"] for x in events):
                events.append({"event_id": i["event_id"], "event": i["event"]})
            key = (d["powertrain_id"], i["event_id"])
            if key in cell:
                warnings.append(f"design {d['label']} ran event {i['event']} more than once in "
                                f"this comparison (jobs {cell[key].id} and {job.id}); job "
                                f"{job.id} (the later) is used")
            cell[key] = job
        events.sort(key=lambda e: (e["event_id"] is None, e["event_id"]))
        base = baseline_design if baseline_design is not None else designs[0]["powertrain_id"]
        if all(d["powertrain_id"] != base for d in designs):
            warnings.append(f"group {first['vehicle']['label']} · "
                            f"{first['parameter_set']['label']} has no job of the baseline "
                            f"design {base}: no ratios there")
            base_in = None
        else:
            base_in = base
        for d in designs:
            d["is_baseline"] = d["powertrain_id"] == base_in

        # per event: damage of one pass and ratios to the baseline on the same event
        per_event: list[dict[str, Any]] = []
        dmg: dict[tuple[int | None, int | None], dict[str, float]] = {}
        for ev in events:
            for d in designs:
                job = cell.get((d["powertrain_id"], ev["event_id"]))
                if job is None:
                    continue
                cs = forces(job)
                dmg[(d["powertrain_id"], ev["event_id"])] = {
                    c.name: float(pseudo_damage(c, **fs.to_dict())) for c in cs.channels}
                for c in cs.channels:
                    channel_units.setdefault(c.name, c.units)
        for ev in events:
            bd = dmg.get((base_in, ev["event_id"]))
            for d in designs:
                key = (d["powertrain_id"], ev["event_id"])
                if key not in dmg:
                    continue
                chans = {}
                for ch, dv in dmg[key].items():
                    rd = _ratio(dv, bd.get(ch)) if bd is not None else None
                    chans[ch] = {"damage": dv, "ratio_damage": rd,
                                 "ratio_del": rd ** (1.0 / fs.k) if rd is not None else None}
                per_event.append({"event_id": ev["event_id"], "event": ev["event"],
                                  "powertrain_id": d["powertrain_id"],
                                  "job_id": cell[key].id, "channels": chans})

        # the schedule, per design; "each event once" takes the events every design ran
        sched_events = events
        if schedule_row is None:
            sched_events = [ev for ev in events
                            if all((d["powertrain_id"], ev["event_id"]) in cell for d in designs)]
            for ev in events:
                if ev not in sched_events:
                    lacking = [d["label"] for d in designs
                               if (d["powertrain_id"], ev["event_id"]) not in cell]
                    warnings.append(f"event {ev['event']} is left out of '{IMPLIED_SCHEDULE_NAME}': "
                                    f"no succeeded job of {', '.join(lacking)} on it")
            if not sched_events:
                raise InputError("no event was run by every compared design: nothing to "
                                 "combine over the events (compare fewer designs)")
        sched, mapping = _schedule_for_group(schedule_row, sched_events)
        sched_rows: list[dict[str, Any]] = []
        results: dict[int | None, Any] = {}
        for d in designs:
            missing = [se.event for se in sched.events
                       if (d["powertrain_id"], mapping[se.event]) not in cell]
            if missing:
                raise InputError(
                    f"schedule {sched.name!r}: design {d['label']} has no succeeded job on "
                    f"event(s) {', '.join(map(repr, missing))} under "
                    f"{first['vehicle']['label']} · {first['parameter_set']['label']}; run "
                    "them (or compare without that design)")
            loads = {se.event: forces(cell[(d["powertrain_id"], mapping[se.event])])
                     for se in sched.events}
            results[d["powertrain_id"]] = schedule_damage(loads, sched, fs)
        for d in designs:
            res = results[d["powertrain_id"]]
            ratios = (schedule_ratios(res, results[base_in]) if base_in in results else {})
            chans = {}
            for ch, r in res.to_dict()["channels"].items():
                rr = ratios.get(ch, {})
                chans[ch] = {**r, "ratio_del": rr.get("del"), "ratio_damage": rr.get("damage")}
            sched_rows.append({
                "powertrain_id": d["powertrain_id"],
                "job_ids": {se.event: cell[(d["powertrain_id"], mapping[se.event])].id
                            for se in sched.events},
                "channels": chans})
        group_key = f"g{gi + 1}"
        out_groups.append({
            "key": group_key, "vehicle": first["vehicle"],
            "parameter_set": first["parameter_set"], "baseline_powertrain_id": base_in,
            "designs": designs, "events": events, "per_event": per_event,
            "schedule_events": [{"event": se.event, "repeats": se.repeats,
                                 "event_id": mapping[se.event]} for se in sched.events],
            "schedule": sched_rows})
        for d in designs:
            columns.append({"group": group_key, "powertrain_id": d["powertrain_id"],
                            "label": d["label"], "vehicle": first["vehicle"]["label"],
                            "parameter_set": first["parameter_set"]["label"],
                            "baseline": d["is_baseline"],
                            "varies": [] if d["is_baseline"] or base_in is None else ["design"]})

    distinct = {
        "design": sorted({i["design"]["label"] for i in info.values()}),
        "parameter_set": sorted({i["parameter_set"]["label"] for i in info.values()}),
        "vehicle": sorted({i["vehicle"]["label"] for i in info.values()}),
        "event": sorted({i["event"] for i in info.values()}),
    }
    if schedule_row is not None:
        from vmast.fatigue import load_schedule

        sc = load_schedule(f"schedule {schedule_row.id}", text=schedule_row.toml)
        sched_doc: dict[str, Any] = {
            "id": schedule_row.id, "name": schedule_row.name, "version": schedule_row.version,
            "implied": False, "equivalent_cycles": sc.equivalent_cycles, "combine": sc.combine}
        if not schedule_row.used:
            schedule_row.used = True  # immutable from now on: results refer to it
    else:
        sched_doc = {"id": None, "name": IMPLIED_SCHEDULE_NAME, "version": None,
                     "implied": True, "equivalent_cycles": 1.0e6, "combine": "sum"}
    sched_doc["events"] = out_groups[0]["schedule_events"]
    return jsonable({
        "mode": "paired",
        "settings": fo.model_dump(),
        "schedule": sched_doc,
        "baseline_design": baseline_design if baseline_design is not None
        else out_groups[0]["baseline_powertrain_id"],
        "axes": {"groups_by": ["vehicle", "parameter_set"], "columns_vary": "design",
                 "distinct": distinct,
                 "varies": [k for k in ("design", "parameter_set", "vehicle")
                            if len(distinct[k]) > 1]},
        "channels": [{"channel": ch, "units": u} for ch, u in channel_units.items()],
        "jobs": list(info.values()),
        "skipped": skipped,
        "groups": out_groups,
        "columns": columns,
        "warnings": warnings,
    })
