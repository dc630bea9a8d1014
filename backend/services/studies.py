"""Design studies in the service: ``POST /api/studies`` → a :class:`~backend.models.Study`
row and a runner thread in the API process.

Stage 1 (modal objectives and constraints) runs in the runner thread (milliseconds a design).
Stage 2 (``del`` objectives) runs as ordinary jobs of one batch through the job queue and the
workers: one ``drivefile`` job per event of the schedule — unless a succeeded drive-file job
for the same event, vehicle and parameters already exists, whose drive file is then reused —
and one ``shake`` job per design and event (each design stored as a powertrain setup); the
runner waits for them, reads their mount loads and combines them with the schedule
(:func:`vmast.fatigue.schedule_damage`). The designs table (``study.json``) is stored in the
data directory when the study ends. Cancelling a study cancels its queued and running jobs.

A study whose runner is gone (the API process restarted) is marked failed at start-up
(:func:`recover_studies`); its jobs and results stay.
"""

from __future__ import annotations

import logging
import threading
import time
import tomllib
from typing import Any

from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.db import rows_changed, session_factory
from backend.models import Batch, Event, Job, Result, Setup, Study, as_utc, utcnow
from backend.services.batches import JobStateError, enqueue
from backend.services.jobs import load_result_group
from backend.services.setups import create_setup
from backend.settings import Settings
from backend.storage import json_bytes
from backend.store import CorruptData, get_store, put_content
from backend.validation import BodyId
from vmast.errors import ConfigError, InputError, VmastError

__all__ = ["StudyRequest", "create_study", "start_study", "run_study_row", "study_dict",
           "study_designs", "cancel_study", "recover_studies", "best_toml",
           "ServiceDelEvaluator"]

log = logging.getLogger(__name__)

#: the runner writes progress at most this often [s] and polls its jobs at this interval
PROGRESS_INTERVAL_S = 0.25
POLL_S = 0.25
#: best designs stored as powertrain setups (of a Pareto set: the first ones)
MAX_BEST_SETUPS = 20
FINAL = ("succeeded", "failed", "cancelled")


class StudyRequest(BaseModel):
    """Body of ``POST /api/studies`` (JSON). A TOML body is the study file alone."""

    model_config = ConfigDict(extra="forbid")
    study: dict[str, Any] | str = Field(description="the study file: TOML text or its JSON "
                                        "form (docs/studies.md)")
    powertrain_id: BodyId | None = Field(None, description="powertrain setup (default: the "
                                      "study's powertrain, a setup id or name)")
    vehicle_id: BodyId | None = Field(None, description="vehicle setup (del objectives)")
    params_id: BodyId | None = Field(None, description="drive-file parameters (del objectives; "
                                  "default: the study's [shaking] preset)")
    schedule: dict[str, Any] | str | None = Field(None, description="schedule (del "
                                                  "objectives): TOML text or JSON")
    schedule_id: BodyId | None = Field(None, description="or a stored schedule setup "
                                    "(POST /api/schedules)")
    events: dict[str, BodyId] = Field(default_factory=dict, description="schedule event name → "
                                   "event id (default: the event of that name, or id)")


class StudyCancelledError(VmastError):
    pass


def _setup(s: Session, sid: int, kind: str, field: str) -> Setup:
    row = s.get(Setup, sid)
    if row is None:
        raise InputError(f"{field} = {sid}: no such {kind} setup")
    if row.kind != kind:
        raise InputError(f"{field} = {sid}: setup {sid} is a {row.kind}, not a {kind}")
    return row


def _powertrain(s: Session, spec, powertrain_id: int | None) -> Setup:
    if powertrain_id is not None:
        return _setup(s, powertrain_id, "powertrain", "powertrain_id")
    ref = spec.powertrain
    if ref is None:
        raise InputError("study key powertrain: give the powertrain setup id or name (or "
                         "powertrain_id)")
    if isinstance(ref, int) or (isinstance(ref, str) and ref.isdigit()):
        return _setup(s, int(ref), "powertrain", "study key powertrain")
    rows = list(s.scalars(select(Setup).where(Setup.kind == "powertrain", Setup.name == ref)
                          .order_by(Setup.id)))
    if not rows:
        have = sorted({r for r in s.scalars(select(Setup.name)
                                            .where(Setup.kind == "powertrain"))})
        raise InputError(f"study key powertrain = {ref!r}: no powertrain setup of that name "
                         f"(have: {', '.join(have) or 'none'})")
    return rows[-1]  # the latest version of that name


def _event_for(s: Session, name: str, given: dict[str, int], i: int) -> Event:
    if name in given:
        ev = s.get(Event, given[name])
        if ev is None:
            raise InputError(f"events.{name} = {given[name]}: event {given[name]} does not "
                             "exist")
        return ev
    rows = list(s.scalars(select(Event).where(Event.name == name).order_by(Event.id)))
    if len(rows) == 1:
        return rows[0]
    if not rows and name.isdigit() and s.get(Event, int(name)) is not None:
        return s.get(Event, int(name))  # type: ignore[return-value]
    if rows:
        raise InputError(f"schedule events[{i}].event = {name!r}: events "
                         f"{', '.join(str(r.id) for r in rows)} are all named so; give "
                         f"events = {{{name!r}: <id>}}")
    raise InputError(f"schedule events[{i}].event = {name!r}: no event of that name or id; "
                     f"upload it or map it with events = {{{name!r}: <event id>}}")


def create_study(s: Session, req: StudyRequest) -> Study:
    """Validate the study against its inputs and add the row (flushed, not committed)."""
    from vmast.config import check_compatible, load_powertrain, load_vehicle
    from vmast.fatigue import load_schedule
    from vmast.studies import StudyProblem, load_study

    if isinstance(req.study, str):
        spec = load_study("study", text=req.study, name="study")
    else:
        spec = load_study(req.study, name="study")
    pt = _powertrain(s, spec, req.powertrain_id)
    label = f"powertrain {pt.name!r} v{pt.version} (id {pt.id})"
    base = tomllib.loads(pt.toml)
    problem = StudyProblem(spec, base, label=label, text=pt.toml, study_label="study")
    vehicle = params = None
    sched_json = None
    event_ids: dict[str, int] = {}
    if problem.del_idx:
        k = problem.del_idx[0]
        if req.schedule is not None and req.schedule_id is not None:
            raise InputError("give schedule or schedule_id, not both")
        if req.schedule_id is not None:
            srow = _setup(s, req.schedule_id, "schedule", "schedule_id")
            srow.used = True
            req = req.model_copy(update={"schedule": srow.toml})
        need = [f for f, v in (("schedule", req.schedule), ("vehicle_id", req.vehicle_id))
                if v is None]
        if need:
            raise ConfigError(f"study: objectives[{k}].kind = \"del\" needs a schedule, a "
                              f"vehicle and events: give {' and '.join(need)}")
        assert req.vehicle_id is not None and req.schedule is not None
        vehicle = _setup(s, req.vehicle_id, "vehicle", "vehicle_id")
        if req.params_id is not None:
            params = _setup(s, req.params_id, "params", "params_id")
        sched = (load_schedule("schedule", text=req.schedule, name="schedule")
                 if isinstance(req.schedule, str) else load_schedule(req.schedule,
                                                                    name="schedule"))
        vcfg = load_vehicle(f"vehicle {vehicle.id}", text=vehicle.toml)
        check_compatible(vcfg, load_powertrain(base, name=label),
                         vehicle_name=f"vehicle {vehicle.id} ({vehicle.name})",
                         powertrain_name=label)
        for i, e in enumerate(sched.events):
            event_ids[e.event] = _event_for(s, e.event, req.events, i).id
        unknown = sorted(set(req.events) - set(event_ids))
        if unknown:
            raise InputError(f"events: {', '.join(map(repr, unknown))} are not events of the "
                             f"schedule ({', '.join(sched.event_names)})")
        sched_json = sched.model_dump(mode="json")
    elif req.schedule is not None or req.schedule_id is not None or req.vehicle_id is not None:
        raise InputError("schedule, schedule_id and vehicle_id are only for studies with del "
                         "objectives")
    row = Study(name=spec.name or f"study on {pt.name}", spec=spec.model_dump(mode="json"),
                powertrain_id=pt.id, vehicle_id=vehicle.id if vehicle else None,
                params_id=params.id if params else None, schedule=sched_json,
                event_ids=event_ids, status="queued", message="queued",
                summary={"designs_planned": spec.n_samples})
    for used in (pt, vehicle, params):
        if used is not None:
            used.used = True
    s.add(row)
    s.flush()
    return row


# -- the runner -----------------------------------------------------------------------------

class _Progress:
    """Throttled progress writes; raises StudyCancelled once the row is no longer running."""

    def __init__(self, settings: Settings, study_id: int) -> None:
        self.settings = settings
        self.id = study_id
        self.last = 0.0
        self.highest = 0.0

    def __call__(self, fraction: float, message: str) -> None:
        self.highest = max(self.highest, min(max(float(fraction), 0.0), 1.0))
        now = time.monotonic()
        if now - self.last < PROGRESS_INTERVAL_S:
            return
        self.last = now
        with session_factory(self.settings).begin() as s:
            res = s.execute(update(Study).where(Study.id == self.id, Study.status == "running")
                            .values(progress=self.highest, message=str(message)[:500])
                            .execution_options(synchronize_session=False))
            if rows_changed(res) != 1:
                raise StudyCancelledError(f"study {self.id} was cancelled")


class ServiceDelEvaluator:
    """Stage 2 through the job queue: drive files reused or computed once per event, one
    ``shake`` job per design and event, all in the study's batch."""

    def __init__(self, settings: Settings, study_id: int, spec, schedule, event_ids,
                 vehicle_id: int, params_id: int | None, design_label: str):
        self.settings = settings
        self.study_id = study_id
        self.spec = spec
        self.schedule = schedule
        self.event_ids = event_ids
        self.vehicle_id = vehicle_id
        self.params_id = params_id
        self.design_label = design_label
        self.drive_jobs: dict[str, int] = {}
        self.reused: dict[str, int] = {}
        self.setups: dict[int, int] = {}  # design index → powertrain setup id
        self.batch_id: int | None = None

    def _drive_options(self) -> dict[str, Any]:
        from backend.services.pipeline import JobOptions

        return JobOptions.model_validate({"preset": self.spec.shaking.preset}).model_dump()

    def _shake_options(self) -> dict[str, Any]:
        from backend.services.pipeline import JobOptions

        return JobOptions.model_validate({
            "method": self.spec.shaking.method, "init": self.spec.shaking.init,
            "fatigue": self.spec.fatigue.model_dump(), "outputs": "loads"}).model_dump()

    def _batch(self, s: Session) -> Batch:
        if self.batch_id is not None:
            b = s.get(Batch, self.batch_id)
            assert b is not None
            return b
        b = Batch(kind="study", options={"study_id": self.study_id})
        s.add(b)
        s.flush()
        self.batch_id = b.id
        s.execute(update(Study).where(Study.id == self.study_id).values(batch_id=b.id)
                  .execution_options(synchronize_session=False))
        return b

    def _reusable(self, s: Session, event_id: int) -> int | None:
        """A succeeded drive-file job of the same event, vehicle and parameters."""
        q = (select(Job).join(Result, Result.job_id == Job.id)
             .where(Job.kind.in_(("drivefile", "full")), Job.status == "succeeded",
                    Job.event_id == event_id, Job.vehicle_id == self.vehicle_id,
                    Result.group == "drive")
             .order_by(Job.id.desc()))
        q = q.where(Job.params_id.is_(None) if self.params_id is None
                    else Job.params_id == self.params_id)
        want = self.spec.shaking.preset if self.params_id is None else None
        for job in s.scalars(q):
            if self.params_id is None and (job.options or {}).get("preset") != want:
                continue
            return job.id
        return None

    def _wait(self, ids: list[int], progress, what: str) -> dict[int, Job]:
        while True:
            with session_factory(self.settings)() as s:
                rows = {j.id: j for j in s.scalars(select(Job).where(Job.id.in_(ids)))}
                for j in rows.values():
                    s.expunge(j)
            done = sum(j.status in FINAL for j in rows.values())
            progress(done / max(len(ids), 1), f"{what}: {done}/{len(ids)} jobs finished")
            if done == len(ids):
                return rows
            time.sleep(POLL_S)

    def _ensure_drives(self, progress) -> None:
        new: list[int] = []
        with session_factory(self.settings).begin() as s:
            for name in self.schedule.event_names:
                if name in self.drive_jobs:
                    continue
                eid = int(self.event_ids[name])
                jid = self._reusable(s, eid)
                if jid is not None:
                    self.drive_jobs[name] = jid
                    self.reused[name] = jid
                    continue
                b = self._batch(s)
                job = Job(kind="drivefile", event_id=eid, vehicle_id=self.vehicle_id,
                          params_id=self.params_id, options=self._drive_options(),
                          status="queued", message="queued")
                b.jobs.append(job)
                s.flush()
                self.drive_jobs[name] = job.id
                new.append(job.id)
        if not new:
            return
        enqueue(self.settings, new)
        rows = self._wait(new, progress, "drive files")
        bad = [j for j in rows.values() if j.status != "succeeded"]
        if bad:
            j = bad[0]
            raise VmastError(f"stage 2: drive-file job {j.id} (event {j.event_id}) "
                             f"{j.status}: {j.error or j.message}")

    def __call__(self, designs, powertrains, progress) -> None:
        from vmast.config import dump_toml
        from vmast.fatigue import schedule_damage
        from vmast.studies.stage2 import apply_dels, del_channels

        names = self.schedule.event_names
        self._ensure_drives(lambda f, m: progress(0.1 * f, m))
        jobs_of: dict[int, list[int]] = {}
        with session_factory(self.settings).begin() as s:
            b = self._batch(s)
            opts = self._shake_options()
            for d, pt in zip(designs, powertrains, strict=True):
                label = "baseline" if d.index < 0 else f"design {d.index}"
                row = create_setup(s, "powertrain", dump_toml(pt),
                                   name=f"{self.design_label} {label}"[:200])
                row.used = True
                self.setups[d.index] = row.id
                ids = []
                for name in names:
                    j = Job(kind="shake", event_id=int(self.event_ids[name]),
                            vehicle_id=self.vehicle_id, powertrain_id=row.id,
                            params_id=self.params_id, source_job_id=self.drive_jobs[name],
                            options=opts, status="queued", message="queued")
                    b.jobs.append(j)
                    s.flush()
                    ids.append(j.id)
                jobs_of[d.index] = ids
                d.jobs = list(ids)
        all_ids = [j for ids in jobs_of.values() for j in ids]
        enqueue(self.settings, all_ids)
        rows = self._wait(all_ids, lambda f, m: progress(0.1 + 0.85 * f, m), "stage 2")
        chans = del_channels(self.spec)
        with session_factory(self.settings)() as s:
            for d in designs:
                loads = {}
                err = None
                for name, jid in zip(names, jobs_of[d.index], strict=True):
                    j = rows[jid]
                    if j.status != "succeeded":
                        err = f"stage 2: shake job {jid} (event {name!r}) {j.status}: " \
                              f"{j.error or j.message}"
                        break
                    r = s.scalar(select(Result).where(Result.job_id == jid,
                                                      Result.group == "loads"))
                    if r is None:
                        err = f"stage 2: shake job {jid} has no loads"
                        break
                    cs = load_result_group(self.settings, r, s)
                    missing = [c for c in chans if c not in cs]
                    if missing:
                        err = (f"stage 2: shake job {jid} has no load channel "
                               f"{', '.join(missing)} (have {', '.join(cs.names)})")
                        break
                    loads[name] = cs.select(chans)
                if err is not None:
                    d.error = err
                    continue
                try:
                    apply_dels(self.spec, d, schedule_damage(
                        loads, self.schedule, self.spec.fatigue.model_dump(), channels=chans))
                except VmastError as e:
                    d.error = f"stage 2: {e}"
        progress(1.0, "stage 2 done")


def _finish(settings: Settings, study_id: int, **values: Any) -> bool:
    with session_factory(settings).begin() as s:
        res = s.execute(update(Study).where(Study.id == study_id, Study.status == "running")
                        .values(finished_at=utcnow(), **values)
                        .execution_options(synchronize_session=False))
        return rows_changed(res) == 1


def _cancel_batch_jobs(s: Session, batch_id: int | None) -> None:
    if batch_id is None:
        return
    s.execute(update(Job).where(Job.batch_id == batch_id,
                                Job.status.in_(("queued", "running")))
              .values(status="cancelled", message="cancelled (study cancelled)",
                      finished_at=utcnow())
              .execution_options(synchronize_session=False))


def run_study_row(settings: Settings, study_id: int) -> None:
    """Run study ``study_id`` (queued → running → succeeded | failed | cancelled)."""
    from vmast.fatigue import load_schedule
    from vmast.studies import StudyCancelled, StudyProblem, load_study, run_study

    with session_factory(settings).begin() as s:
        res = s.execute(update(Study).where(Study.id == study_id, Study.status == "queued")
                        .values(status="running", started_at=utcnow(), message="started")
                        .execution_options(synchronize_session=False))
        if rows_changed(res) != 1:
            return
        st = s.get(Study, study_id)
        assert st is not None
        pt = s.get(Setup, st.powertrain_id)
        assert pt is not None
        spec = load_study(dict(st.spec), name=f"study {study_id}")
        label = f"powertrain {pt.name!r} v{pt.version} (id {pt.id})"
        pt_text, sched_json, event_ids = pt.toml, st.schedule, dict(st.event_ids or {})
        pt_id = pt.id
        vehicle_id, params_id = st.vehicle_id, st.params_id
    prog = _Progress(settings, study_id)
    evaluator: ServiceDelEvaluator | None = None
    try:
        problem = StudyProblem(spec, tomllib.loads(pt_text), label=label, text=pt_text,
                               study_label=f"study {study_id}")
        if problem.del_idx:
            assert sched_json is not None and vehicle_id is not None
            evaluator = ServiceDelEvaluator(
                settings, study_id, spec, load_schedule(sched_json, name="schedule"),
                event_ids, vehicle_id, params_id, f"study {study_id}")
        result = run_study(problem, del_evaluator=evaluator, progress=prog,
                           should_stop=None)
        doc = result.to_dict()
        with session_factory(settings).begin() as s:
            best_setups = []
            for n, idx in enumerate(result.best[:MAX_BEST_SETUPS], start=1):
                sid = evaluator.setups.get(idx) if evaluator else None
                if sid is None:
                    row = create_setup(s, "powertrain", result.best_toml(idx),
                                       name=f"study {study_id} best {n} (design {idx})")
                    sid = row.id
                best_setups.append({"design": idx, "powertrain_id": sid})
            doc["service"] = {"study_id": study_id, "best_setups": best_setups,
                              "batch_id": evaluator.batch_id if evaluator else None,
                              "drive_jobs": evaluator.drive_jobs if evaluator else {},
                              "reused_drive_jobs": evaluator.reused if evaluator else {},
                              "baseline_powertrain_id": pt_id,
                              "baseline_setup_id": (evaluator.setups.get(-1)
                                                    if evaluator else None)}
        rel, _ = put_content(settings, "studies", json_bytes(doc), ".json")
        summ = dict(doc["summary"], best=result.best, best_setups=best_setups,
                    batch_id=doc["service"]["batch_id"])
        _finish(settings, study_id, status="succeeded", progress=1.0,
                message=result.message[:500], result_path=rel, summary=summ)
    except (StudyCancelled, StudyCancelledError):
        log.info("study %s cancelled", study_id)
        with session_factory(settings).begin() as s:
            st = s.get(Study, study_id)
            _cancel_batch_jobs(s, st.batch_id if st else None)
    except Exception as e:  # noqa: BLE001 - every failure ends the study with its message
        log.exception("study %s failed", study_id) if not isinstance(e, VmastError) else \
            log.info("study %s failed: %s", study_id, e)
        msg = str(e) if isinstance(e, VmastError) else f"{type(e).__name__}: {e}"
        _finish(settings, study_id, status="failed", error=msg, message="failed")
        with session_factory(settings).begin() as s:
            st = s.get(Study, study_id)
            _cancel_batch_jobs(s, st.batch_id if st else None)


def start_study(settings: Settings, study_id: int) -> threading.Thread:
    """Run the study in a daemon thread of this process."""
    t = threading.Thread(target=run_study_row, args=(settings, study_id),
                         name=f"study-{study_id}", daemon=True)
    t.start()
    return t


def recover_studies(settings: Settings) -> int:
    """Mark studies whose runner died with a previous process as failed (start-up)."""
    with session_factory(settings).begin() as s:
        res = s.execute(update(Study).where(Study.status.in_(("queued", "running")))
                        .values(status="failed", message="failed", finished_at=utcnow(),
                                error="interrupted: the service restarted while the study "
                                      "ran; submit it again (finished drive files are reused)")
                        .execution_options(synchronize_session=False))
        return rows_changed(res)


def cancel_study(s: Session, st: Study) -> Study:
    res = s.execute(update(Study).where(Study.id == st.id,
                                        Study.status.in_(("queued", "running")))
                    .values(status="cancelled", message="cancelled", finished_at=utcnow())
                    .execution_options(synchronize_session=False))
    s.refresh(st)
    if rows_changed(res) != 1:
        raise JobStateError(f"study {st.id} is already {st.status}; only queued or running "
                            "studies can be cancelled")
    _cancel_batch_jobs(s, st.batch_id)
    return st


def study_dict(st: Study) -> dict[str, Any]:
    started, finished = as_utc(st.started_at), as_utc(st.finished_at)
    return {"id": st.id, "name": st.name, "status": st.status, "progress": st.progress,
            "message": st.message, "error": st.error, "powertrain_id": st.powertrain_id,
            "vehicle_id": st.vehicle_id, "params_id": st.params_id, "batch_id": st.batch_id,
            "event_ids": st.event_ids, "study": st.spec, "summary": st.summary,
            "created_at": as_utc(st.created_at), "started_at": started,
            "finished_at": finished,
            "elapsed_s": ((finished or utcnow()) - started).total_seconds() if started else None}


def study_designs(settings: Settings, st: Study) -> dict[str, Any]:
    """The stored ``study.json`` of a finished study."""
    import json

    from backend.services.results import NotReady

    if st.result_path is None:
        raise NotReady(f"study {st.id} is {st.status} ({100 * st.progress:.0f} %): the designs "
                       "table is stored when it has finished")
    try:
        return json.loads(get_store(settings).get(st.result_path))
    except FileNotFoundError:
        raise CorruptData(f"study {st.id}: its stored designs table {st.result_path} is "
                          "missing") from None


def best_toml(settings: Settings, s: Session, st: Study, n: int) -> str:
    doc = study_designs(settings, st)
    best = doc.get("service", {}).get("best_setups", [])
    if not 1 <= n <= len(best):
        raise LookupError(f"study {st.id} has {len(best)} stored best design(s); no best {n}")
    row = s.get(Setup, best[n - 1]["powertrain_id"])
    if row is None:
        raise LookupError(f"study {st.id}: the setup of best design {n} is gone")
    return row.toml
