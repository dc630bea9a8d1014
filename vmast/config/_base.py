"""Shared machinery of the TOML configuration files.

Each kind of file is a pydantic model with ``extra="forbid"``; :func:`load_model`
reads TOML text or a file and turns every validation problem into one
:class:`vmast.errors.ConfigError` whose message names the file, the key path and the
offending value.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, TypeVar

import tomli_w
from pydantic import AfterValidator, BaseModel, ConfigDict, PrivateAttr, ValidationError

from vmast.errors import ConfigError

__all__ = ["StrictModel", "Finite", "Vec3", "load_model", "dump_toml", "format_validation_error",
           "MAX_PROBLEMS"]


def _finite(x: float) -> float:
    if not math.isfinite(x):
        raise ValueError(f"must be a finite number, got {x!r}")
    return x


Finite = Annotated[float, AfterValidator(_finite)]
Vec3 = tuple[Finite, Finite, Finite]


class StrictModel(BaseModel):
    """Base of all configuration models: unknown keys are errors, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False,
                              allow_inf_nan=True, populate_by_name=True)

    # what the configuration was read from (file path or label), for later messages
    _source: str | None = PrivateAttr(default=None)

    @property
    def source(self) -> str | None:
        """The file (or label) :func:`load_model` read this configuration from."""
        return self._source

    def __eq__(self, other: object) -> bool:
        # equal content is equal configuration, whatever file it was read from
        if not isinstance(other, BaseModel):
            return NotImplemented
        return type(self) is type(other) and self.__dict__ == other.__dict__

    __hash__ = BaseModel.__hash__


M = TypeVar("M", bound=BaseModel)


MAX_PROBLEMS = 8  # a message lists at most this many problems


def format_validation_error(exc: ValidationError, source: str, kind: str) -> str:
    """The problems as one readable line: ``file: kind key key.path = value: message; ...``.

    The file is named once; past :data:`MAX_PROBLEMS` the rest are counted. When the
    top level both lacks required keys and has unknown ones the message asks whether the
    file is of that kind at all (e.g. a vehicle file given as the powertrain).
    """
    items = []
    top_missing = top_unknown = 0
    for err in exc.errors():
        loc = ""
        for part in err.get("loc", ()):
            loc += f"[{part}]" if isinstance(part, int) else (f".{part}" if loc else str(part))
        msg = err.get("msg", "invalid")
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if err.get("type") == "extra_forbidden":
            msg = "unknown key"
            top_unknown += len(err.get("loc", ())) == 1
        elif err.get("type") == "missing":
            msg = "required key is missing"
            top_missing += len(err.get("loc", ())) == 1
        inp = err.get("input")
        parts = tuple(err.get("loc", ()))
        if err.get("type") == "missing" and parts and isinstance(parts[-1], int) \
                and isinstance(inp, (list, tuple)):
            # a list one item short: name the list and its value, not the missing index
            loc = loc[: loc.rindex("[")]
            msg = f"too few values ({len(inp)}; item {parts[-1] + 1} is missing)"
        val = "" if (err.get("type") == "missing" and not isinstance(inp, (list, tuple))) \
            or isinstance(inp, dict) else f" = {inp!r}"
        items.append(f"{kind}: {msg}" if not loc else f"{kind} key {loc}{val}: {msg}")
    text = "; ".join(items[:MAX_PROBLEMS])
    if len(items) > MAX_PROBLEMS:
        text += f"; and {len(items) - MAX_PROBLEMS} more problem(s)"
    if top_missing >= 2 and top_unknown >= 1:
        text += f" (is this a {kind} file?)"
    return f"{source}: {text}"


def source_label(source: object, *, kind: str, name: str | None = None) -> str:
    """What to call a configuration source in messages: ``name``, the path or ``<kind>``."""
    return name or (str(source) if isinstance(source, (str, Path)) else f"<{kind}>")


def read_toml(source: str | Path | dict[str, Any], *, kind: str, text: str | None = None,
              label: str) -> dict[str, Any]:
    """The parsed content of a configuration: a dict as given, TOML ``text``, or the file at
    ``source``; read and syntax errors become :class:`ConfigError` naming ``label``."""
    if isinstance(source, dict):
        return dict(source)
    if text is None:
        try:
            text = Path(source).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"{label}: {kind} file not found") from None
        except (OSError, UnicodeDecodeError) as e:
            raise ConfigError(f"{label}: cannot read {kind} file: {e}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{label}: not valid TOML: {e}") from None


def load_model(model: type[M], source: str | Path | dict[str, Any], *, kind: str,
               text: str | None = None, name: str | None = None) -> M:
    """Validate a configuration given as a path, TOML text or an already parsed dict.

    Parameters
    ----------
    model : pydantic model class
    source : path, or dict of the parsed content
    kind : str
        What the file is ("vehicle", "powertrain", "drive-file parameters"), for messages.
    text : str, optional
        TOML text to parse instead of reading ``source``.
    name : str, optional
        What to call the source in messages (default: the path, or ``<kind>``).
    """
    label = source_label(source, kind=kind, name=name)
    data = read_toml(source, kind=kind, text=text, label=label)
    try:
        obj = model.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_validation_error(e, label, kind)) from None
    if isinstance(obj, StrictModel):
        obj._source = label
    return obj


def load_toml_text(model: type[M], text: str, *, kind: str, name: str | None = None) -> M:
    """Validate TOML text (e.g. an API request body)."""
    return load_model(model, name or f"<{kind}>", kind=kind, text=text, name=name)


def dump_toml(model: BaseModel) -> str:
    """The model as TOML text (round-trips through :func:`load_model`)."""
    return tomli_w.dumps(model.model_dump(mode="json", exclude_none=True, by_alias=True))
