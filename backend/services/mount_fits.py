"""Bushing tests and mount fits: upload test data, fit it as a ``mount_fit`` job, put the fitted
model into a powertrain design.

* :func:`ingest_mount_test` parses every uploaded file with the core
  (:func:`vmast.mounts.data.table_from_files`) before anything is stored; bad data gives one
  :class:`vmast.errors.InputError` naming the file, row and column.
* :func:`queue_mount_fit` adds a batch with one ``mount_fit`` job (``options.mount_test_id``
  and the fit options); the caller commits and then enqueues, as for every job.
* :func:`run_mount_fit` is the job's computation (called by the pipeline for that kind): the
  fit report, the plot figure and the fitted mount tables, stored as the job's summary.
* :func:`insert_fitted_mount` writes the fitted tables into a powertrain: a new version of
  that design (default) or a new design.
"""

from __future__ import annotations

import tomllib
from typing import Any, Literal

import tomli_w
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy.orm import Session

from backend.models import Batch, Job, MountTest, Setup, as_utc
from backend.services.events import UploadedFile, safe_filename
from backend.settings import Settings
from backend.storage import sha256
from backend.store import put_content
from backend.validation import BodyId
from vmast.errors import InputError

__all__ = ["FitRequest", "InsertRequest", "ingest_mount_test", "mount_test_dict",
           "queue_mount_fit", "run_mount_fit", "insert_fitted_mount", "fit_of_job"]

MAX_TEST_FILES = 200


class FitRequest(BaseModel):
    """Body of ``POST /api/mount-tests/{id}/fits`` (the options of ``vmast mount fit``)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    axis: Literal["x", "y", "z"] = Field("z", description="mount-frame axis of the test")
    mount: str = Field("A", min_length=1, max_length=50, description="mount name to write")
    maxwell: int = Field(3, ge=0, le=8, description="Maxwell branches")
    slip: int = Field(0, ge=0, le=6, description="slip (Jenkins) elements")
    hydro: bool = Field(False, description="fit a hydromount fluid branch")
    static_rate_n_per_mm: float | None = Field(None, ge=0, description="fixed static rate "
                                               "[N/mm]")
    holdout_amplitude_mm: float | None = Field(None, gt=0, description="amplitude left out "
                                               "and predicted [mm]")
    preload_n: float | None = Field(None, description="rows of this preload [N]")


class InsertRequest(BaseModel):
    """Body of ``POST /api/mount-fits/{job_id}/insert``."""

    model_config = ConfigDict(extra="forbid")
    powertrain_id: BodyId = Field(description="powertrain design to start from")
    mount: str | None = Field(None, max_length=50,
                              description="mount to put the model in (default: the fit's)")
    mode: Literal["version", "new"] = Field("version", description="a new version of the "
                                            "design, or a new design")
    name: str | None = Field(None, max_length=200, description="name of the new design")


def ingest_mount_test(settings: Settings, s: Session, files: list[UploadedFile], *,
                      name: str | None = None) -> MountTest:
    """Parse, check and store uploaded bushing test files; return the new (flushed) row."""
    from vmast.mounts.data import table_from_files

    if not files:
        raise InputError("no files: send a test table or sine-test CSV files in 'files'")
    if len(files) > MAX_TEST_FILES:
        raise InputError(f"{len(files)} files: at most {MAX_TEST_FILES} per bushing test")
    files = [UploadedFile(safe_filename(f.filename, fallback=f"test{i + 1}.csv"), f.data)
             for i, f in enumerate(files)]
    for f in files:
        if not f.data:
            raise InputError(f"{f.filename}: the file is empty")
    table = table_from_files([(f.filename, f.data) for f in files])
    csv = table.to_csv()
    stored = []
    for f in files:   # everything parsed: now store
        rel, h = put_content(settings, "mount-tests/raw", f.data, ".csv")
        stored.append({"source": f.filename, "path": rel, "sha256": h})
    meta = {"files": stored, "points": len(table),
            "amplitudes_mm": [float(a) for a in table.amplitudes_mm],
            "frequency_range_hz": [float(table.frequency_hz.min()),
                                   float(table.frequency_hz.max())],
            "kind": "sine tests" if any(f.data.lstrip()[:200].lower().find(b"time_s") >= 0
                                        for f in files) else "table"}
    row = MountTest(name=(name or "").strip()[:200] or files[0].filename.rsplit(".", 1)[0],
                    table_csv=csv, content_hash=sha256(csv.encode()), meta=meta)
    s.add(row)
    s.flush()
    return row


def _table(row: MountTest):
    from vmast.mounts.data import parse_test_table

    return parse_test_table(row.table_csv, source=f"mount test {row.id} ({row.name})")


def mount_test_dict(row: MountTest, *, with_rows: bool = False) -> dict[str, Any]:
    d: dict[str, Any] = {"id": row.id, "name": row.name, "content_hash": row.content_hash,
                         "created_at": as_utc(row.created_at), **(row.meta or {})}
    if with_rows:
        t = _table(row)
        d["rows"] = [{"frequency_hz": float(t.frequency_hz[i]),
                      "amplitude_mm": float(t.amplitude_mm[i]),
                      "stiffness_n_per_mm": float(t.stiffness_n_per_mm[i]),
                      "loss_angle_deg": float(t.loss_angle_deg[i]),
                      "preload_n": None if t.preload_n is None else float(t.preload_n[i])}
                     for i in range(len(t))]
    return d


def queue_mount_fit(s: Session, test: MountTest, req: FitRequest) -> Job:
    """Check the request against the data and add a batch with one ``mount_fit`` job."""
    from vmast.mounts.data import table_from_files
    from vmast.mounts.fit import _check, _Layout, amplitude_groups

    table = table_from_files([(f"mount test {test.id} ({test.name})", test.table_csv)],
                             preload_n=req.preload_n)
    lay = _Layout(req.static_rate_n_per_mm, req.maxwell, req.slip, req.hydro)
    if req.holdout_amplitude_mm is None:
        _check(table, lay, amplitude_groups(table.amplitude_mm))   # bad requests fail now
    opts = {"mount_test_id": test.id, **req.model_dump()}
    batch = Batch(kind="mount_fit", options=opts)
    s.add(batch)
    job = Job(kind="mount_fit", options=opts, status="queued", message="queued")
    batch.jobs.append(job)
    s.flush()
    return job


def run_mount_fit(test_csv: str, source: str, options: dict[str, Any], progress=None):
    """The ``mount_fit`` job: fit, report, figure, fitted tables (a ``PipelineOutput``)."""
    from backend.services.pipeline import PipelineOutput
    from vmast.mounts.data import table_from_files
    from vmast.mounts.fit import fit_mount
    from vmast.mounts.plot import fit_figure

    req = FitRequest.model_validate({k: v for k, v in options.items() if k != "mount_test_id"})
    if progress:
        progress(0.05, "reading the test data")
    table = table_from_files([(source, test_csv)], preload_n=req.preload_n)
    if progress:
        progress(0.1, "fitting")
    res = fit_mount(table, n_maxwell=req.maxwell, n_slip=req.slip, hydro=req.hydro,
                    static_rate_n_per_mm=req.static_rate_n_per_mm,
                    holdout_amplitude_mm=req.holdout_amplitude_mm, axis=req.axis)
    res.report["mount"] = req.mount
    if progress:
        progress(0.9, "plotting")
    summary = {"kind": "mount_fit", "options": dict(options), "fit": res.report,
               "figure": fit_figure(res.report, res.model),
               "tables": res.tables(req.mount, req.axis),
               "toml": tomli_w.dumps(res.tables(req.mount, req.axis))}
    return PipelineOutput(groups={}, summary=summary)


def fit_of_job(settings: Settings, s: Session, job: Job) -> dict[str, Any]:
    """The stored summary of a succeeded ``mount_fit`` job."""
    from backend.services.results import job_result

    if job.kind != "mount_fit":
        raise InputError(f"job {job.id} is a {job.kind} job, not a mount fit")
    return job_result(settings, s, job)


def insert_fitted_mount(settings: Settings, s: Session, job: Job, req: InsertRequest) -> Setup:
    """A powertrain setup with the fit's tables in ``req.mount`` (new version or new design)."""
    from backend.services.setups import create_setup
    from vmast.mounts.files import insert_mount_fragment

    fit = fit_of_job(settings, s, job)
    pt_row = s.get(Setup, req.powertrain_id)
    if pt_row is None or pt_row.kind != "powertrain":
        raise InputError(f"powertrain_id = {req.powertrain_id}: no such powertrain design")
    frag = fit["tables"]
    (fit_mount_name, tables), = frag["mounts"].items()
    target = req.mount or fit_mount_name
    frag = {"mounts": {target: tables}}
    label = f"powertrain {pt_row.name!r} v{pt_row.version} (id {pt_row.id})"
    new, changes = insert_mount_fragment(tomllib.loads(pt_row.toml), frag, source=label)
    axis = fit["fit"]["axis"]
    if req.mode == "new":
        new["name"] = (req.name or f"{new.get('name') or pt_row.name} + fitted {target} "
                       f"{axis}")[:200]
        row = create_setup(s, "powertrain", tomli_w.dumps(new), name=new["name"])
    else:
        row = create_setup(s, "powertrain", tomli_w.dumps(new), name=req.name, parent=pt_row)
    row.changes = changes  # type: ignore[attr-defined]  (reported, not stored)
    return row
