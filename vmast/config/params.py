"""Drive-file processing parameters (``drivefile-params.toml``).

Two presets: ``thesis`` (the recipe of Yang 2014, Chapter 4, exactly) and ``accurate``
(the default: the same structure with the known error sources removed). A parameters
file names a ``preset`` and overrides any field of it; :func:`params_for_preset` builds
the preset's values, :func:`resolve_params` merges a file's overrides onto them.

Units at this boundary: Hz, mm, samples. Every field is documented in
``docs/drivefile.md``.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from vmast.config._base import Finite, StrictModel

__all__ = [
    "DriveFileParams", "PRESETS", "DEFAULT_PRESET", "params_for_preset", "resolve_params",
]

PRESETS = ("thesis", "accurate")
DEFAULT_PRESET = "accurate"

InitialProcessing = Literal["none", "offset", "detrend", "offset+detrend"]
EdgeMode = Literal["edge", "zero", "mean", "window"]


def _odd_window(v: int) -> int:
    if v < 3 or v % 2 == 0:
        raise ValueError(f"running-mean window must be an odd number of samples >= 3 "
                         f"(m = 2n + 1), got {v!r}")
    return v


class DriveFileParams(StrictModel):
    """Every setting of drive-file generation (see ``docs/drivefile.md``).

    The field defaults are the ``accurate`` preset (``DriveFileParams()`` equals
    ``params_for_preset("accurate")``).
    """

    preset: Literal["thesis", "accurate"] = "accurate"

    # step 1: preprocessing
    initial_processing: InitialProcessing = "none"
    lowpass_hz: Finite = Field(80.0, description="zero-phase Butterworth low-pass cut-off "
                               "[Hz]; 0 skips the filter")
    lowpass_order: int = Field(8, ge=1, le=12)

    # step 2: rigid fit
    centripetal_iterations: int = Field(2, ge=0, le=10, description="refits with the "
                                        "centripetal terms ω×(ω×r) added back")

    # step 3/4: integration
    integration: Literal["running_mean", "frequency_domain"] = "frequency_domain"
    highpass_hz: Finite = Field(0.5, description="frequency-domain integration: zero-phase "
                                "high-pass cut-off [Hz]")
    highpass_order: int = Field(4, ge=1, le=12, description="order of the high-pass "
                                "(Butterworth magnitude, applied zero-phase)")
    velocity_window: int = Field(513, description="running-mean window for the reference-"
                                 "point velocities [samples, odd]")
    edge_mode: EdgeMode = "edge"
    rms_recovery: Literal["none", "direct", "bandpass"] = "none"
    rms_band_hz: tuple[Finite, Finite] = (1.0, 20.0)
    rms_band_order: int = Field(4, ge=1, le=12)
    euler_integrator: Literal["heun", "spectral"] = "spectral"
    restore_dc_rate: bool = Field(True, description="restore the near-DC body rate "
                                  "produced by the nonlinear ZYX kinematics")
    kinematic_iterations: int = Field(2, ge=1, le=20)
    gravity_compensation: Literal["auto", "on", "off"] = Field(
        "auto", description="auto: on when the vehicle file says dc_coupled = true")
    use_gyro: bool = Field(True, description="use angular-rate channels for ω when the "
                           "vehicle file names them")

    # step 5: flexibility
    flexibility: bool = True
    flex_window: int = Field(129, description="running-mean window for flexibility "
                             "[samples, odd] (running_mean integration)")
    flex_highpass_hz: Finite = Field(2.0, description="high-pass cut-off for flexibility "
                                     "(frequency_domain integration) [Hz]")
    relative_limit_mm: Finite = Field(3.0, gt=0.0, description="largest allowed change of "
                                      "any accelerometer-to-accelerometer distance [mm]")
    flex_window_auto: bool = Field(False, description="halve flex_window until the "
                                   "relative-displacement limit holds")

    # diagnostics
    small_rotation_limit_deg: Finite = Field(10.0, gt=0.0)

    # event quality (docs/quality.md): spikes, drop-outs, clipping, offsets, drift
    qa: Literal["warn", "refuse", "repair"] = Field(
        "warn", description="warn: list the faults found; refuse: fail naming them; repair: "
        "interpolate spikes and drop-outs up to 20 ms, list the changes")

    @field_validator("velocity_window", "flex_window")
    @classmethod
    def _windows(cls, v: int) -> int:
        return _odd_window(v)

    @field_validator("highpass_hz", "flex_highpass_hz")
    @classmethod
    def _positive(cls, v: float) -> float:
        if v <= 0.0:
            raise ValueError(f"cut-off frequency must be positive, got {v!r}")
        return v

    @field_validator("lowpass_hz")
    @classmethod
    def _lowpass(cls, v: float) -> float:
        if v < 0.0:
            raise ValueError(f"cut-off frequency must be positive (or 0: no low-pass), got {v!r}")
        return v

    @model_validator(mode="after")
    def _band(self) -> DriveFileParams:
        lo, hi = self.rms_band_hz
        if not 0.0 < lo < hi:
            raise ValueError(f"rms_band_hz must be (low, high) with 0 < low < high, got "
                             f"{self.rms_band_hz!r}")
        return self


_PRESET_VALUES: dict[str, dict[str, Any]] = {
    "thesis": dict(
        preset="thesis", initial_processing="offset", lowpass_hz=50.0, lowpass_order=4,
        centripetal_iterations=0, integration="running_mean", velocity_window=513,
        edge_mode="edge", rms_recovery="direct", euler_integrator="heun",
        restore_dc_rate=False, gravity_compensation="off", use_gyro=False,
        flexibility=True, flex_window=129, relative_limit_mm=3.0,
    ),
    "accurate": dict(
        preset="accurate", initial_processing="none", lowpass_hz=80.0, lowpass_order=8,
        centripetal_iterations=2, integration="frequency_domain", highpass_hz=0.5,
        highpass_order=4, rms_recovery="none", euler_integrator="spectral",
        restore_dc_rate=True, kinematic_iterations=2, gravity_compensation="auto",
        use_gyro=True, flexibility=True, flex_highpass_hz=2.0, relative_limit_mm=3.0,
    ),
}


def params_for_preset(preset: str | None = None, **overrides: Any) -> DriveFileParams:
    """The parameters of a preset (default ``accurate``), with keyword overrides."""
    name = preset or DEFAULT_PRESET
    if name not in _PRESET_VALUES:
        from vmast.errors import ConfigError
        raise ConfigError(f"unknown drive-file preset {name!r} (have {', '.join(PRESETS)})")
    return DriveFileParams.model_validate({**_PRESET_VALUES[name], **overrides})


def resolve_params(data: dict[str, Any], *, preset: str | None = None) -> dict[str, Any]:
    """Merge a parameters file's keys onto its preset's values (``preset`` wins if given)."""
    name = preset or data.get("preset") or DEFAULT_PRESET
    if name not in _PRESET_VALUES:
        return dict(data)  # let validation report the bad preset name
    merged = {**_PRESET_VALUES[name], **data}
    merged["preset"] = name
    return merged
