"""Configuration files (TOML): vehicle, powertrain and drive-file processing parameters.

``load_vehicle``, ``load_powertrain`` and ``load_params`` take a path, TOML text
(``text=``) or a parsed dict and raise :class:`vmast.errors.ConfigError` naming the
file, the key and the value. ``check_compatible`` reports a mount named in one file and
missing from the other.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vmast.config._base import dump_toml, load_model
from vmast.config.params import DriveFileParams, params_for_preset, resolve_params
from vmast.config.powertrain import PowertrainConfig
from vmast.config.vehicle import VehicleConfig
from vmast.errors import ConfigError

__all__ = [
    "VehicleConfig", "PowertrainConfig", "load_vehicle", "load_powertrain",
    "check_compatible", "dump_toml", "DriveFileParams", "load_params", "params_for_preset",
]


def load_vehicle(source: str | Path | dict[str, Any], *, text: str | None = None,
                 name: str | None = None) -> VehicleConfig:
    """Read and validate a vehicle file."""
    return load_model(VehicleConfig, source, kind="vehicle", text=text, name=name)


def load_powertrain(source: str | Path | dict[str, Any], *, text: str | None = None,
                    name: str | None = None) -> PowertrainConfig:
    """Read and validate a powertrain file."""
    return load_model(PowertrainConfig, source, kind="powertrain", text=text, name=name)


def load_params(source: str | Path | dict[str, Any] | None = None, *, text: str | None = None,
                name: str | None = None, preset: str | None = None) -> DriveFileParams:
    """Read and validate a drive-file parameters file.

    The file's ``preset`` (or the ``preset`` argument, which wins; default ``accurate``)
    supplies every value the file does not set. ``source=None`` gives the bare preset.
    """
    import tomllib

    kind = "drive-file parameters"
    label = name or (str(source) if isinstance(source, (str, Path)) else f"<{kind}>")
    if source is None and text is None:
        data: dict[str, Any] = {}
    elif isinstance(source, dict):
        data = dict(source)
    else:
        if text is None:
            try:
                text = Path(source).read_text(encoding="utf-8")  # type: ignore[arg-type]
            except FileNotFoundError:
                raise ConfigError(f"{label}: {kind} file not found") from None
            except (OSError, UnicodeDecodeError) as e:
                raise ConfigError(f"{label}: cannot read {kind} file: {e}") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{label}: not valid TOML: {e}") from None
    return load_model(DriveFileParams, resolve_params(data, preset=preset), kind=kind,
                      name=label)


def check_compatible(vehicle: VehicleConfig, powertrain: PowertrainConfig, *,
                     vehicle_name: str = "vehicle", powertrain_name: str = "powertrain") -> None:
    """Raise :class:`ConfigError` if the two files do not name the same mounts."""
    v, p = set(vehicle.mounts), set(powertrain.mounts)
    for m in sorted(v - p):
        raise ConfigError(f"{powertrain_name}: mounts.{m} is in {vehicle_name} but missing here")
    for m in sorted(p - v):
        raise ConfigError(f"{vehicle_name}: mounts.{m} is in {powertrain_name} but missing here")
