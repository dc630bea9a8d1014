"""SQLAlchemy 2 models: the database is the truth about events, setups, jobs and results.

Array data never lives in SQL: rows reference files under the data directory by a path
relative to it, named by the SHA-256 of their content.

Ids are never reused: SQLite tables use ``AUTOINCREMENT`` (:func:`backend.db.create_all`
rebuilds tables of older databases that lack it), PostgreSQL sequences never go back.

Job status values: ``queued`` → ``running`` → ``succeeded`` | ``failed`` | ``cancelled``;
a ``succeeded`` job whose stored results fail their integrity check becomes ``corrupt``.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

__all__ = [
    "Base", "Event", "EventChannel", "Setup", "Batch", "Job", "Result", "WorkerHeartbeat",
    "JOB_STATUSES", "FINAL_STATUSES", "SETUP_KINDS", "JOB_KINDS", "utcnow", "MountTest", "Study",
]

JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled", "corrupt")
FINAL_STATUSES = ("succeeded", "failed", "cancelled", "corrupt")
SETUP_KINDS = ("vehicle", "powertrain", "params", "schedule")
JOB_KINDS = ("drivefile", "shake", "full", "mount_fit")


def utcnow() -> datetime:
    """The current time, timezone-aware UTC."""
    return datetime.now(UTC)


class UTCDateTime(DateTime):
    """Timezone-aware timestamps (SQLite stores them naive; they are UTC)."""

    def __init__(self) -> None:
        super().__init__(timezone=True)


def as_utc(t: datetime | None) -> datetime | None:
    """A timestamp read back from the database, as aware UTC (SQLite drops the zone)."""
    if t is None:
        return None
    return t.replace(tzinfo=UTC) if t.tzinfo is None else t.astimezone(UTC)


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class Event(Base):
    """A measured (or synthetic) proving-ground event: one set of equally sampled channels."""

    __tablename__ = "events"
    __table_args__ = ({"sqlite_autoincrement": True},)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    kind: Mapped[str] = mapped_column(String(10))  # "dac" | "rpc3"
    n_samples: Mapped[int] = mapped_column(Integer)
    rate_hz: Mapped[float] = mapped_column(Float)
    duration_s: Mapped[float] = mapped_column(Float)
    #: NPZ of all channels (relative to the data dir), one array per channel id
    array_path: Mapped[str] = mapped_column(String(300))
    content_hash: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    channels: Mapped[list[EventChannel]] = relationship(
        back_populates="event", cascade="all, delete-orphan", order_by="EventChannel.position",
        passive_deletes=True)


class EventChannel(Base):
    """One channel of an event, with the uploaded file it came from."""

    __tablename__ = "event_channels"
    __table_args__ = (UniqueConstraint("event_id", "name"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    event_id: Mapped[int] = mapped_column(ForeignKey("events.id", ondelete="CASCADE"), index=True)
    position: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(200))  # channel id ("1" … "9", RPC names)
    title: Mapped[str] = mapped_column(String(300), default="")
    units: Mapped[str] = mapped_column(String(50), default="")
    samples: Mapped[int] = mapped_column(Integer)
    rate_hz: Mapped[float] = mapped_column(Float)
    dt: Mapped[float] = mapped_column(Float)
    t0: Mapped[float] = mapped_column(Float, default=0.0)
    #: sanitised original file name (for display only; never used as a path)
    source: Mapped[str] = mapped_column(String(300))
    #: stored original file, relative to the data dir, named by its content hash
    file_path: Mapped[str] = mapped_column(String(300))
    file_hash: Mapped[str] = mapped_column(String(64))
    meta: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)

    event: Mapped[Event] = relationship(back_populates="channels")


class Setup(Base):
    """An immutable-once-used version of a vehicle, powertrain, drive-file parameters or
    duty-cycle schedule file.

    Versions of one design form a family (``root_id``); ``parent_id`` is the version it was
    derived from. A design variant is a new family whose ``derived_from_id`` names the setup
    it started from. Once ``used`` by a job (a schedule: by a comparison) a row is never
    changed again.
    """

    __tablename__ = "setups"
    __table_args__ = (UniqueConstraint("kind", "root_id", "version"),
                      Index("ix_setups_kind", "kind"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(20))  # vehicle | powertrain | params
    name: Mapped[str] = mapped_column(String(200))
    version: Mapped[int] = mapped_column(Integer, default=1)
    root_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    parent_id: Mapped[int | None] = mapped_column(ForeignKey("setups.id"), nullable=True)
    #: a design variant: the setup (another family) it was derived from
    derived_from_id: Mapped[int | None] = mapped_column(ForeignKey("setups.id"), nullable=True)
    toml: Mapped[str] = mapped_column(Text)
    content_hash: Mapped[str] = mapped_column(String(64))
    used: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class Batch(Base):
    """The jobs queued by one ``POST /api/jobs`` (events × powertrains)."""

    __tablename__ = "batches"
    __table_args__ = ({"sqlite_autoincrement": True},)

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(20))
    options: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    jobs: Mapped[list[Job]] = relationship(back_populates="batch", order_by="Job.id")


class Job(Base):
    """One unit of work: its inputs (ids + options), state, heartbeat and results."""

    __tablename__ = "jobs"
    #: ids never reused (AUTOINCREMENT on SQLite); the indexes serve the keyset-paginated
    #: job list with its filters (newest first) and the reaper's scans
    __table_args__ = (Index("ix_jobs_status", "status"),
                      Index("ix_jobs_status_id", "status", "id"),
                      Index("ix_jobs_batch_id_id", "batch_id", "id"),
                      Index("ix_jobs_event_id_id", "event_id", "id"),
                      Index("ix_jobs_powertrain_id_id", "powertrain_id", "id"),
                      Index("ix_jobs_status_heartbeat", "status", "heartbeat_at"),
                      Index("ix_jobs_finished_at", "finished_at"),
                      {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    batch_id: Mapped[int | None] = mapped_column(ForeignKey("batches.id"), index=True,
                                                 nullable=True)
    kind: Mapped[str] = mapped_column(String(20))
    event_id: Mapped[int | None] = mapped_column(ForeignKey("events.id"), nullable=True)
    vehicle_id: Mapped[int | None] = mapped_column(ForeignKey("setups.id"), nullable=True)
    powertrain_id: Mapped[int | None] = mapped_column(ForeignKey("setups.id"), nullable=True)
    params_id: Mapped[int | None] = mapped_column(ForeignKey("setups.id"), nullable=True)
    #: for ``shake``: the drivefile/full job whose drive file is shaken
    source_job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"), nullable=True)
    options: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)

    status: Mapped[str] = mapped_column(String(20), default="queued")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    message: Mapped[str] = mapped_column(Text, default="queued")
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    worker_id: Mapped[str | None] = mapped_column(String(200), nullable=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)

    batch: Mapped[Batch | None] = relationship(back_populates="jobs")
    results: Mapped[list[Result]] = relationship(back_populates="job", order_by="Result.id",
                                                 cascade="all, delete-orphan")


class Result(Base):
    """A result file of a job: one group of channels (NPZ) or the JSON summary."""

    __tablename__ = "results"
    __table_args__ = (UniqueConstraint("job_id", "group"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), index=True)
    #: "summary" (JSON), "drive", "loads", "motion", or a drive-file plot array
    #: ("accel_measured", "accel_rigid", "accel_reproduced", "euler", "flex", "relative")
    group: Mapped[str] = mapped_column(String(50))
    format: Mapped[str] = mapped_column(String(10))  # "npz" | "json"
    path: Mapped[str] = mapped_column(String(300))  # relative to the data dir
    content_hash: Mapped[str] = mapped_column(String(64))
    #: channel list of an NPZ group: [{"name", "units"}], and dt / t0 / n
    meta: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    job: Mapped[Job] = relationship(back_populates="results")


class WorkerHeartbeat(Base):
    """Liveness of worker processes (written by the workers; read by ``/api/health``)."""

    __tablename__ = "worker_heartbeats"

    worker_id: Mapped[str] = mapped_column(String(200), primary_key=True)
    pid: Mapped[int] = mapped_column(Integer)
    hostname: Mapped[str] = mapped_column(String(200))
    started_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    last_seen: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class MountTest(Base):
    """Uploaded bushing test data of one mount axis (a test table or sine-test histories),
    kept as the checked, normalised table; the uploaded files are stored by content hash.
    A ``mount_fit`` job refers to it by ``options.mount_test_id``."""

    __tablename__ = "mount_tests"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    #: normalised CSV (frequency_hz, amplitude_mm, stiffness_n_per_mm, loss_angle_deg[, preload_n])
    table_csv: Mapped[str] = mapped_column(Text)
    content_hash: Mapped[str] = mapped_column(String(64))
    #: uploaded files: [{"source", "path", "sha256"}], points, amplitudes, frequency range
    meta: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
class Study(Base):
    """A design study (``backend/services/studies.py``): the study file, its inputs, state
    and progress; the designs table is a JSON file in the data dir (``result_path``); the
    stage-2 shaking jobs are ordinary jobs of batch ``batch_id``."""

    __tablename__ = "studies"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), default="")
    spec: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    powertrain_id: Mapped[int] = mapped_column(ForeignKey("setups.id"))
    vehicle_id: Mapped[int | None] = mapped_column(ForeignKey("setups.id"), nullable=True)
    params_id: Mapped[int | None] = mapped_column(ForeignKey("setups.id"), nullable=True)
    #: the schedule (JSON form) and its events → event ids, for del objectives
    schedule: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    event_ids: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    batch_id: Mapped[int | None] = mapped_column(ForeignKey("batches.id"), nullable=True)
    status: Mapped[str] = mapped_column(String(20), default="queued")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    message: Mapped[str] = mapped_column(Text, default="queued")
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    result_path: Mapped[str | None] = mapped_column(String(300), nullable=True)
    summary: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
