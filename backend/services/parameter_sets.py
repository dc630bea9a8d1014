"""Parameter sets: which drive-file parameters a job (or a run-form choice) resolves to.

A job names its drive-file parameters by a stored setup (``params_id``), a preset
(``options.preset``) or neither (the default preset). Different choices can resolve to the
same parameters ("default preset" = "preset: accurate"); the comparison groups jobs by the
resolved content (``key``, the SHA-256 that ``content_hash`` of a stored setup also is) and
the run form de-duplicates by it.
"""

from __future__ import annotations

import json
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.models import Job, Setup
from backend.storage import sha256
from vmast.errors import InputError

__all__ = ["parameter_set_of_job", "resolve_choice", "list_choices", "setup_label"]


def setup_label(row: Setup) -> str:
    """``"#7 PF 2.4 basic v2"`` — id, name and version (as the dashboard writes it)."""
    return f"#{row.id} {row.name}" + (f" v{row.version}" if row.version > 1 else "")


def _key(model: Any) -> str:
    return sha256(json.dumps(model.model_dump(mode="json"), sort_keys=True).encode())


def _preset(preset: str | None) -> dict[str, Any]:
    from vmast.config.params import DEFAULT_PRESET, PRESETS, params_for_preset

    name = preset or DEFAULT_PRESET
    if name not in PRESETS:
        raise InputError(f"preset = {preset!r}: choose one of {', '.join(PRESETS)}")
    label = f"{name} preset" + (" (default)" if preset is None else "")
    return {"key": _key(params_for_preset(name)), "label": label, "params_id": None,
            "preset": name}


def resolve_choice(s: Session, *, params_id: int | None = None,
                   preset: str | None = None) -> dict[str, Any]:
    """``{"key", "label", "params_id", "preset"}`` of one parameter choice."""
    if params_id is None:
        return _preset(preset)
    row = s.get(Setup, params_id)
    if row is None or row.kind != "params":
        raise InputError(f"params_id = {params_id}: no such drive-file parameters setup")
    from vmast.config import load_params

    model = load_params(f"params {row.id}", text=row.toml)
    return {"key": _key(model), "label": setup_label(row), "params_id": row.id,
            "preset": model.preset}


def parameter_set_of_job(s: Session, job: Job) -> dict[str, Any]:
    """The parameter set of a job; a shaking job inherits it from the job that made its drive
    file; a shaking job of an uploaded drive file has none (``key`` ``"drive:<event>"``)."""
    seen = set()
    while job.kind == "shake" and job.source_job_id is not None and job.id not in seen:
        seen.add(job.id)
        src = s.get(Job, job.source_job_id)
        if src is None:
            break
        job = src
    if job.kind == "shake":
        return {"key": "uploaded-drive", "label": "uploaded drive file", "params_id": None,
                "preset": None}
    return resolve_choice(s, params_id=job.params_id, preset=(job.options or {}).get("preset"))


def list_choices(s: Session) -> list[dict[str, Any]]:
    """Every choice of the run form with its key: the default, each preset, each stored set."""
    from vmast.config.params import PRESETS

    out = [{"choice": "", **_preset(None)}]
    out += [{"choice": f"preset:{p}", **_preset(p)} for p in PRESETS]
    for row in s.scalars(select(Setup).where(Setup.kind == "params").order_by(Setup.id)):
        out.append({"choice": str(row.id), **resolve_choice(s, params_id=row.id)})
    return out
