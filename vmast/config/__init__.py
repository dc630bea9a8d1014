"""Configuration files (TOML): vehicle, powertrain and drive-file processing parameters.

``load_vehicle``, ``load_powertrain`` and ``load_params`` take a path, TOML text
(``text=``) or a parsed dict and raise :class:`vmast.errors.ConfigError` naming the
file, the key and the value. ``check_compatible`` reports a mount named in one file and
missing from the other.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vmast.config._base import dump_toml, load_model, read_toml, source_label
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
    kind = "drive-file parameters"
    label = source_label(source, kind=kind, name=name)
    if source is None and text is None:
        data: dict[str, Any] = {}
    else:
        data = read_toml(source if source is not None else label, kind=kind, text=text,
                         label=label)
    return load_model(DriveFileParams, resolve_params(data, preset=preset), kind=kind,
                      name=label)


def check_compatible(vehicle: VehicleConfig, powertrain: PowertrainConfig, *,
                     vehicle_name: str | None = None, powertrain_name: str | None = None) -> None:
    """Raise :class:`ConfigError` if the two files do not name the same mounts, or a link of
    the powertrain follows a chassis point the vehicle file does not define (a
    ``[locations.<point>]`` or a mount; a vehicle mount that a link follows need not be a
    powertrain mount: a torque rod replacing a mount).

    The message names the file lacking the mount, the key (``mounts.<name>``) and where
    the other file puts it. ``vehicle_name``/``powertrain_name`` default to the files
    the configurations were loaded from.
    """
    vname = vehicle_name or vehicle.source or "vehicle"
    pname = powertrain_name or powertrain.source or "powertrain"
    v, p = set(vehicle.mounts), set(powertrain.mounts)

    def have(names: set[str]) -> str:
        return ", ".join(sorted(names)) or "none"

    points = {lk.chassis_point for lk in powertrain.links.values()}
    for l_name, lk in powertrain.links.items():
        if lk.chassis_point not in vehicle.locations and lk.chassis_point not in v:
            raise ConfigError(
                f"{vname}: vehicle key locations.{lk.chassis_point} is missing: {pname} "
                f"links.{l_name}.chassis_point = {lk.chassis_point!r} needs its drive channels "
                f"{lk.chassis_point}_x, _y, _z (chassis_mm = {list(lk.chassis_mm)}); the "
                f"vehicle has locations {have(set(vehicle.locations))} and mounts {have(v)}")
    for m in sorted(v - p - points):
        raise ConfigError(
            f"{pname}: powertrain key mounts.{m} is missing: {vname} names mount {m!r} "
            f"(location_mm = {list(vehicle.mounts[m].location_mm)}); the powertrain has "
            f"mounts {have(p)}")
    for m in sorted(p - v):
        raise ConfigError(
            f"{vname}: vehicle key mounts.{m} is missing: {pname} names mount {m!r} "
            f"(location_mm = {list(powertrain.mounts[m].location_mm)}); the vehicle has "
            f"mounts {have(v)}")
