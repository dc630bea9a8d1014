"""The vehicle file: accelerometers, channel map, reference point and mount points.

Accepted verbatim in the form shown in ``examples/pf24/vehicle.toml``. Locations are in
the global (vehicle) frame [mm]: x rearward, y to the right, z up (docs/conventions.md).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from vmast.config._base import StrictModel, Vec3

__all__ = ["VehicleConfig", "AccelerometerConfig", "VehicleMountConfig", "InputConfig",
           "GyroConfig", "LocationConfig"]


class InputConfig(StrictModel):
    acceleration_units: Literal["g", "mm/s^2", "m/s^2"] = "g"  # of every accelerometer channel
    dc_coupled: bool = False


def _channel_ids(v: tuple[str, str, str]) -> tuple[str, str, str]:
    for axis, ch in zip("xyz", v, strict=True):
        if not ch.strip():
            raise ValueError(f"channel id for {axis} is empty")
        if ch != ch.strip():
            raise ValueError(f"channel id {ch!r} ({axis}) has leading or trailing spaces")
    return v


AccelerationUnits = Literal["g", "mm/s^2", "m/s^2"]


class AccelerometerConfig(StrictModel):
    location_mm: Vec3
    channels: tuple[str, str, str] = Field(description="channel ids for x, y, z")
    polarity: tuple[int, int, int] = (1, 1, 1)
    units: tuple[AccelerationUnits, AccelerationUnits, AccelerationUnits] | None = Field(
        None, description="units of the x, y, z channels; default input.acceleration_units")

    @field_validator("channels")
    @classmethod
    def _channels(cls, v: tuple[str, str, str]) -> tuple[str, str, str]:
        return _channel_ids(v)

    @field_validator("polarity")
    @classmethod
    def _polarity(cls, v: tuple[int, int, int]) -> tuple[int, int, int]:
        for p in v:
            if p not in (1, -1):
                raise ValueError(f"polarity must be +1 or -1, got {p!r}")
        return v


class VehicleMountConfig(StrictModel):
    location_mm: Vec3
    accelerometer: str


class GyroConfig(StrictModel):
    """Optional angular-rate channels of the chassis (body x, y, z), used for ω."""

    channels: tuple[str, str, str] = Field(description="channel ids for ωx, ωy, ωz")
    units: Literal["deg/s", "rad/s"] = "deg/s"
    polarity: tuple[int, int, int] = (1, 1, 1)

    @field_validator("channels")
    @classmethod
    def _channels(cls, v: tuple[str, str, str]) -> tuple[str, str, str]:
        return _channel_ids(v)

    @field_validator("polarity")
    @classmethod
    def _polarity(cls, v: tuple[int, int, int]) -> tuple[int, int, int]:
        return AccelerometerConfig._polarity(v)


class LocationConfig(StrictModel):
    """An additional chassis location (thesis 4.5, Eq. 4.10): its rigid global displacement
    plus ``flex = Σ flex_i · ratio_i`` over the named accelerometers (ratios in [0, 1])."""

    location_mm: Vec3
    flex_ratios: dict[str, float] = Field(default_factory=dict)

    @field_validator("flex_ratios")
    @classmethod
    def _ratios(cls, v: dict[str, float]) -> dict[str, float]:
        for k, r in v.items():
            if not 0.0 <= r <= 1.0:
                raise ValueError(f"flex ratio of {k!r} must be in [0, 1], got {r!r}")
        return v


class VehicleConfig(StrictModel):
    name: str = ""
    reference_point_mm: Vec3
    input: InputConfig = InputConfig()
    accelerometers: dict[str, AccelerometerConfig]
    mounts: dict[str, VehicleMountConfig]
    gyro: GyroConfig | None = None
    locations: dict[str, LocationConfig] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _cross_checks(self) -> VehicleConfig:
        if len(self.accelerometers) < 3:
            raise ValueError(
                f"accelerometers: at least three triaxial accelerometers are needed, got "
                f"{len(self.accelerometers)} ({', '.join(self.accelerometers) or 'none'})")
        if not self.mounts:
            raise ValueError("mounts: at least one mount is needed")
        seen: dict[str, str] = {}
        for acc_name, acc in self.accelerometers.items():
            for axis, ch in zip("xyz", acc.channels, strict=True):
                if ch in seen:
                    raise ValueError(
                        f"accelerometers.{acc_name}.channels: channel id {ch!r} ({axis}) is "
                        f"already used by {seen[ch]}")
                seen[ch] = f"accelerometers.{acc_name} {axis}"
        if self.gyro is not None:
            for axis, ch in zip("xyz", self.gyro.channels, strict=True):
                if ch in seen:
                    raise ValueError(f"gyro.channels: channel id {ch!r} ({axis}) is already "
                                     f"used by {seen[ch]}")
                seen[ch] = f"gyro {axis}"
        for l_name, loc in self.locations.items():
            for k in loc.flex_ratios:
                if k not in self.accelerometers:
                    raise ValueError(
                        f"locations.{l_name}.flex_ratios: no accelerometer {k!r} (have "
                        f"{', '.join(self.accelerometers)})")
        for m_name, m in self.mounts.items():
            if m.accelerometer not in self.accelerometers:
                raise ValueError(
                    f"mounts.{m_name}.accelerometer = {m.accelerometer!r}: no such accelerometer "
                    f"(have {', '.join(self.accelerometers)})")
        return self

    @property
    def channel_ids(self) -> list[str]:
        """All accelerometer channel ids in order A_x, A_y, A_z, B_x, ..."""
        return [ch for acc in self.accelerometers.values() for ch in acc.channels]
