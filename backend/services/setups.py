"""Setups: versioned vehicle, powertrain, drive-file-parameters and schedule files.

A setup is validated by the core's loader (so the API refuses exactly what the command
line refuses, naming the key and the value), stored as TOML text, and never changed once a
job has used it: editing a used setup makes a new version (``parent_id`` → the old one,
same family ``root_id``), so every result stays reproducible. A design variant
(``derived_from``) is a new family of its own whose ``derived_from_id`` names the setup it
started from.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.models import Setup, as_utc
from backend.storage import sha256
from vmast.errors import ConfigError, InputError

__all__ = ["validate_setup", "create_setup", "update_setup", "KIND_LABEL", "setup_dict",
           "parsed_setup"]

KIND_LABEL = {"vehicle": "vehicle", "powertrain": "powertrain",
              "params": "drive-file parameters", "schedule": "schedule"}


def _load(kind: str, source: str | dict[str, Any], label: str):
    from vmast import config

    fn: Callable[..., Any]
    if kind == "vehicle":
        fn = config.load_vehicle
    elif kind == "powertrain":
        fn = config.load_powertrain
    elif kind == "params":
        fn = config.load_params
    elif kind == "schedule":
        from vmast.fatigue import load_schedule

        fn = load_schedule
    else:  # pragma: no cover - routes only pass the three kinds
        raise InputError(f"unknown setup kind {kind!r}")
    if isinstance(source, dict):
        return fn(source, name=label)
    return fn(label, text=source, name=label)


def validate_setup(kind: str, source: str | dict[str, Any], *, label: str | None = None):
    """Validate TOML text or its JSON form; return (model, toml text to store)."""
    from vmast.config import dump_toml

    label = label or f"<{KIND_LABEL[kind]}>"
    if isinstance(source, str):
        if not source.strip():
            raise ConfigError(f"{label}: empty {KIND_LABEL[kind]} file")
        model = _load(kind, source, label)
        text = source
    elif isinstance(source, dict):
        model = _load(kind, source, label)
        text = dump_toml(model)
    else:
        raise ConfigError(f"{label}: a {KIND_LABEL[kind]} must be TOML text or a JSON object, "
                          f"got {type(source).__name__}")
    return model, text


def _hash(model) -> str:
    return sha256(json.dumps(model.model_dump(mode="json"), sort_keys=True).encode())


def _name(model: Any, kind: str, name: str | None) -> str:
    own = str(getattr(model, "name", None) or "")
    return (name or own or KIND_LABEL[kind]).strip()[:200]


def create_setup(s: Session, kind: str, source: str | dict[str, Any], *,
                 name: str | None = None, parent: Setup | None = None,
                 derived_from: Setup | None = None) -> Setup:
    """Store a new setup, a new version of ``parent``'s family, or (``derived_from``) a
    design variant: a new family of its own that remembers the setup it started from."""
    if parent is not None and parent.kind != kind:
        raise InputError(f"parent_id {parent.id} is a {parent.kind}, not a {kind}")
    if derived_from is not None:
        if parent is not None:
            raise InputError("give parent_id (a new version of the same design) or "
                             "derived_from (a new design), not both")
        if derived_from.kind != kind:
            raise InputError(f"derived_from {derived_from.id} is a {derived_from.kind}, "
                             f"not a {kind}")
    model, text = validate_setup(kind, source)
    row = Setup(kind=kind, name=_name(model, kind, name or (parent.name if parent else None)),
                toml=text, content_hash=_hash(model), used=False,
                derived_from_id=derived_from.id if derived_from is not None else None)
    if derived_from is not None and row.name == derived_from.name:
        raise InputError(f"a new design needs its own name: {row.name!r} is the name of "
                         f"{kind} {derived_from.id}; give name= (or save a new version)")
    if parent is not None:
        root = parent.root_id or parent.id
        last = s.scalar(select(func.max(Setup.version)).where(Setup.root_id == root)) or 1
        row.root_id, row.parent_id, row.version = root, parent.id, last + 1
        if name is None and getattr(model, "name", None):
            row.name = _name(model, kind, None)
    s.add(row)
    s.flush()
    if row.root_id is None:
        row.root_id = row.id
        s.flush()
    return row


def update_setup(s: Session, row: Setup, source: str | dict[str, Any], *,
                 name: str | None = None) -> tuple[Setup, bool]:
    """Edit a setup: in place while unused, else as a new version. Returns (row, created)."""
    if row.used:
        return create_setup(s, row.kind, source, name=name, parent=row), True
    model, text = validate_setup(row.kind, source)
    row.toml, row.content_hash = text, _hash(model)
    row.name = _name(model, row.kind, name or row.name)
    s.flush()
    return row, False


def parsed_setup(row: Setup) -> dict[str, Any]:
    """The setup's validated content as JSON."""
    model, _ = validate_setup(row.kind, row.toml)
    return model.model_dump(mode="json")


def setup_dict(row: Setup, *, with_content: bool = True) -> dict[str, Any]:
    d: dict[str, Any] = {
        "id": row.id, "kind": row.kind, "name": row.name, "version": row.version,
        "root_id": row.root_id, "parent_id": row.parent_id,
        "derived_from_id": row.derived_from_id, "content_hash": row.content_hash,
        "used": row.used, "created_at": as_utc(row.created_at),
    }
    if with_content:
        d["toml"] = row.toml
        d["data"] = parsed_setup(row)
    return d
