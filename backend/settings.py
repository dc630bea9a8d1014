"""Service settings: one pydantic-settings object read from ``VMAST_*`` environment variables.

Built by :func:`get_settings` (never at import time) so that tests and ``vmast serve`` can
override anything. Derived locations (database file, broker folders, results, uploaded
events) all live under ``data_dir`` unless given explicitly.

The settings refuse an unsafe configuration: binding the API to an address other than the
loopback interface without ``VMAST_API_TOKEN``.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from vmast.errors import ConfigError

__all__ = ["Settings", "get_settings", "is_loopback"]


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1)."""
    if host.strip().lower() in {"localhost", "localhost.localdomain"}:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Configuration of the API, the database, the broker and the job execution.

    Every field can be set from the environment as ``VMAST_<FIELD>`` (e.g.
    ``VMAST_DATA_DIR``, ``VMAST_DATABASE_URL``, ``VMAST_BROKER_URL``, ``VMAST_API_TOKEN``).
    """

    model_config = SettingsConfigDict(env_prefix="VMAST_", extra="ignore",
                                      validate_default=True)

    data_dir: Path = Field(Path("./vmast-data"),
                           description="Database file, broker folders, uploads and results.")
    database_url: str = Field("", description="SQLAlchemy URL; default sqlite:///<data_dir>/vmast.db. "
                              "PostgreSQL: postgresql+psycopg://user@host/db")
    broker_url: str = Field("", description="Celery broker URL; default 'filesystem://' with "
                            "folders under <data_dir>/broker. Redis: redis://host:6379/0")
    broker_polling_s: float = Field(0.1, gt=0, description="Filesystem broker polling interval [s].")
    api_token: str | None = Field(None, description="Bearer token required on every /api call.")
    host: str = Field("127.0.0.1", description="Address the API binds to.")
    port: int = Field(8000, ge=0, le=65535)
    max_upload_mb: float = Field(512.0, gt=0, description="Largest request body [MB] (1 MB = 2**20 B).")
    heartbeat_s: float = Field(2.0, gt=0, description="Interval of job and worker heartbeats [s].")
    stale_after_s: float = Field(15.0, gt=0,
                                 description="A running job whose heartbeat is older is stale [s].")
    max_attempts: int = Field(3, ge=1, description="Attempts before a stale job is marked failed.")
    cors_origins: list[str] = Field(default_factory=list,
                                    description="Origins allowed by CORS (closed when empty).")
    frontend_dir: Path | None = Field(None, description="Dashboard files; default <repo>/frontend.")
    # -- storage, disk and retention (docs/operations.md) --------------------------------
    storage_url: str = Field("", description="Where results and event arrays live: empty = the "
                             "data directory; s3://bucket/prefix = S3-compatible object storage.")
    s3_endpoint_url: str | None = Field(None, description="S3 endpoint (MinIO: http://minio:9000); "
                                        "default AWS.")
    s3_region: str | None = Field(None, description="S3 region (default us-east-1).")
    min_free_mb: float = Field(256.0, ge=0, description="Uploads and job results are refused "
                               "(507) when less than this would stay free [MB].")
    retention_days: float | None = Field(None, gt=0, description="Finished jobs older than this "
                                         "lose their arrays (or are deleted) [days]; unset = keep.")
    retention_mode: Literal["arrays", "jobs"] = Field(
        "arrays", description="What retention drops: 'arrays' keeps summaries, 'jobs' deletes jobs.")
    orphan_grace_s: float = Field(3600.0, gt=0, description="Stored files no row refers to are "
                                  "removed by the reaper after this age [s].")
    store_motion: bool = Field(False, description="Store the powertrain motion (float32, plot "
                               "data) instead of recomputing it on demand: faster first plots, "
                               "≈ 30 % more bytes per job.")
    db_busy_timeout_s: float = Field(5.0, gt=0, description="How long an API request waits for "
                                     "another writer's lock (SQLite busy timeout, PostgreSQL "
                                     "lock_timeout) before answering 503 [s].")
    allowed_hosts: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Host names besides loopback and the bound address that requests may name "
                    "in their Host header (comma separated; '*' = any). See backend.security.")
    sse_poll_s: float = Field(0.25, gt=0, le=5,
                              description="How often a progress stream looks for changes [s].")
    max_batch_jobs: int = Field(1000, ge=1, description="Most jobs one POST /api/jobs may queue.")
    max_channel_samples: int = Field(
        2_000_000, ge=1000,
        description="A channel read of more samples needs max_points (an envelope).")

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _split_hosts(cls, v: Any) -> Any:
        if isinstance(v, str):
            return [h.strip() for h in v.split(",") if h.strip()]
        return v

    @model_validator(mode="after")
    def _derive_and_check(self) -> Settings:
        if self.api_token is not None and not self.api_token.strip():
            self.api_token = None
        if not self.database_url:
            self.database_url = f"sqlite:///{(self.data_dir / 'vmast.db').resolve().as_posix()}"
        if not self.broker_url:
            self.broker_url = "filesystem://"
        if not is_loopback(self.host) and self.api_token is None:
            raise ValueError(
                f"host = {self.host!r} is not a loopback address: refusing to serve without an "
                "API token (set VMAST_API_TOKEN, or bind to 127.0.0.1)")
        if self.heartbeat_s >= self.stale_after_s:
            raise ValueError(f"heartbeat_s = {self.heartbeat_s} must be smaller than "
                             f"stale_after_s = {self.stale_after_s}")
        return self

    # -- derived locations ---------------------------------------------------------------
    @property
    def results_dir(self) -> Path:
        """Result files of jobs (content-hashed NPZ / JSON)."""
        return self.data_dir / "results"

    @property
    def events_dir(self) -> Path:
        """Uploaded event files (stored under their content hash) and their NPZ arrays."""
        return self.data_dir / "events"

    @property
    def broker_dir(self) -> Path:
        """Folders of the filesystem broker."""
        return self.data_dir / "broker"

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 2**20)

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")

    @property
    def uses_filesystem_broker(self) -> bool:
        return self.broker_url.startswith("filesystem")

    def broker_transport_options(self) -> dict[str, Any]:
        """Kombu transport options for ``broker_url`` (the folders of the filesystem broker)."""
        if not self.uses_filesystem_broker:
            return {}
        d = self.broker_dir
        return {
            "data_folder_in": str(d / "out"),
            "data_folder_out": str(d / "out"),
            "processed_folder": str(d / "processed"),
            "store_processed": False,
            "polling_interval": self.broker_polling_s,
        }

    def ensure_dirs(self) -> None:
        """Create the data directory and its sub-folders."""
        for p in (self.data_dir, self.results_dir, self.events_dir):
            p.mkdir(parents=True, exist_ok=True)
        if self.uses_filesystem_broker:
            for key in ("data_folder_in", "data_folder_out", "processed_folder"):
                Path(self.broker_transport_options()[key]).mkdir(parents=True, exist_ok=True)


def get_settings(**overrides: Any) -> Settings:
    """Build the settings from the environment plus ``overrides``.

    Raises
    ------
    ConfigError
        On an invalid or unsafe configuration, naming the setting and its value.
    """
    try:
        return Settings(**overrides)
    except ValidationError as e:
        msgs = []
        for err in e.errors():
            loc = ".".join(str(p) for p in err.get("loc", ()))
            msg = err.get("msg", "invalid")
            if msg.startswith("Value error, "):
                msg = msg[len("Value error, "):]
            if loc:
                msgs.append(f"VMAST_{loc.upper()} = {err.get('input')!r}: {msg}")
            else:
                msgs.append(msg)
        raise ConfigError("settings: " + "; ".join(msgs)) from None
