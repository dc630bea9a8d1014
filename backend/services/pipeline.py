"""The job pipeline: calls the numerical core for one job's inputs.

Kinds
-----
``drivefile``
    event + vehicle (+ drive-file parameters) → drive file, report, plot arrays.
``shake``
    a drive file (from a previous ``drivefile``/``full`` job, or the event's channels
    ``A_x … C_z`` [mm]) + powertrain → mount loads, motion, summary, modes, fatigue table.
``full``
    drive file → shaking → fatigue (and simulation-vs-test when the event carries measured
    load channels mapped by ``options.measured_loads``).

This module holds no database or web code: it takes plain inputs and returns a
:class:`PipelineOutput`. The core is imported lazily (``vmast.drivefile``,
``vmast.shaking``, ``vmast.fatigue``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from vmast.errors import ConfigError, InputError
from vmast.io.channel import ChannelSet

__all__ = ["JobOptions", "FatigueOptions", "PipelineInputs", "PipelineOutput", "run_pipeline",
           "fatigue_settings", "DRIVE_CHANNELS"]

Progress = Callable[[float, str], None]

DRIVE_CHANNELS = [f"{a}_{x}" for a in "ABC" for x in "xyz"]
#: N_eq of the damage-equivalent load in a job's fatigue table (one pass of the event)
EVENT_N_EQ = 1.0e6


class FatigueOptions(BaseModel):
    """Rainflow / pseudo-damage settings (stored with every fatigue number)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    k: float = Field(5.0, gt=0, description="S-N slope exponent [-]")
    ref: float = Field(1.0, gt=0, description="Reference range for pseudo-damage [N]")
    measure: Literal["range", "amplitude"] = "range"
    residue: Literal["half", "repeat"] = "half"
    gate: float = Field(0.0, ge=0, description="Gate (hysteresis) filter [N]")


class JobOptions(BaseModel):
    """Options of ``POST /api/jobs`` (unknown keys are refused)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    preset: str | None = Field(None, description="Drive-file preset when no params_id is given")
    method: str = Field("accurate", description="Shaking integration method")
    init: str = Field("static", description="Initial state of the shaking simulation")
    fatigue: FatigueOptions = Field(default_factory=lambda: FatigueOptions.model_validate({}))
    outputs: Literal["all", "loads"] = Field(
        "all", description="'loads': store the drive and loads groups and the fatigue table "
                           "only (no motion group, no rainflow plot data): the design "
                           "studies' stage-2 jobs")
    measured_loads: dict[str, str] = Field(
        default_factory=dict,
        description="Simulated load channel (e.g. 'F_A_z') → measured event channel id")

    @field_validator("method")
    @classmethod
    def _method(cls, v: str) -> str:
        from vmast.shaking.simulate import METHODS

        if v not in METHODS:
            raise ValueError(f"must be one of {', '.join(METHODS)}")
        return v

    @field_validator("init")
    @classmethod
    def _init(cls, v: str) -> str:
        from vmast.shaking.simulate import INITS

        if v not in INITS:
            raise ValueError(f"must be one of {', '.join(INITS)}")
        return v

    @field_validator("preset")
    @classmethod
    def _preset(cls, v: str | None) -> str | None:
        from vmast.config.params import PRESETS

        if v is not None and v not in PRESETS:
            raise ValueError(f"must be one of {', '.join(PRESETS)}")
        return v


def fatigue_settings(opts: FatigueOptions | dict[str, Any]):
    """A core ``FatigueSettings`` from the options."""
    from vmast.fatigue import FatigueSettings

    o = opts if isinstance(opts, FatigueOptions) else FatigueOptions.model_validate(opts)
    return FatigueSettings(**o.model_dump())


@dataclass(frozen=True)
class PipelineInputs:
    """Everything one job needs, as plain values (no ORM objects)."""

    kind: str
    event: ChannelSet | None = None
    drive: ChannelSet | None = None
    vehicle_toml: str | None = None
    powertrain_toml: str | None = None
    params_toml: str | None = None
    options: dict[str, Any] = field(default_factory=dict)
    labels: dict[str, str] = field(default_factory=dict)  # names for messages
    #: ``mount_fit``: the bushing test's normalised table (CSV text) and its label
    mount_test_csv: str | None = None


@dataclass(frozen=True)
class PipelineOutput:
    """Channel groups (stored as NPZ) and the JSON summary of one job."""

    groups: dict[str, ChannelSet]
    summary: dict[str, Any]


def _stage(progress: Progress | None, lo: float, hi: float, name: str = "",
           then: str = "") -> Progress:
    """Map a stage's 0–1 progress onto ``lo``–``hi`` of the job; messages name the stage
    and what is left (``"drive file: rigid fit · then shaking, fatigue"``), and a stage's
    own "done" reads "finished", so the job never says "done" before it is."""
    def p(fraction: float, message: str) -> None:
        if progress is not None:
            f = min(max(float(fraction), 0.0), 1.0)
            msg = "finished" if message.strip().lower() == "done" else message
            if name:
                msg = f"{name}: {msg}" if msg else name
            if then:
                msg = f"{msg} · then {then}"
            progress(lo + (hi - lo) * f, msg)
    return p


def _force_channels(loads: ChannelSet) -> ChannelSet:
    names = [n for n in loads.names if n.startswith("F_")]
    return loads.select(names) if names else loads


def _drivefile(inp: PipelineInputs, progress: Progress):
    from vmast.config import load_params, load_vehicle
    from vmast.drivefile import make_drive_file

    if inp.event is None or inp.vehicle_toml is None:
        raise InputError("a drive-file job needs an event and a vehicle")
    vehicle = load_vehicle(inp.labels.get("vehicle", "<vehicle>"), text=inp.vehicle_toml,
                           name=inp.labels.get("vehicle"))
    params = None
    if inp.params_toml is not None:
        params = load_params(inp.labels.get("params", "<params>"), text=inp.params_toml,
                             name=inp.labels.get("params"))
    opts = JobOptions.model_validate(inp.options)
    kw: dict[str, Any] = {"progress": progress, "known_quality": stored_quality(inp.event)}
    if params is None and opts.preset:
        kw["preset"] = opts.preset
    return make_drive_file(inp.event, vehicle, params, **kw)


def stored_quality(event: ChannelSet) -> dict[str, list] | None:
    """The quality flags the upload found on the event's channels (``meta["quality"]``), when
    every channel has them under today's :func:`vmast.quality.check_key`: the stored samples
    are the ones they were found on, so the drive file of each job need not look again."""
    from vmast.quality import check_key

    key = check_key()
    metas = [c.meta or {} for c in event.channels]
    if not all(isinstance(m.get("quality"), list) and m.get("quality_key") == key
               for m in metas):
        return None
    return {c.name: m["quality"] for c, m in zip(event.channels, metas, strict=True)}


def _shake(drive: ChannelSet, inp: PipelineInputs, progress: Progress):
    from vmast.config import load_powertrain
    from vmast.shaking import half_shaft_torque, modes, shake

    if inp.powertrain_toml is None:
        raise InputError("a shaking job needs a powertrain")
    pt = load_powertrain(inp.labels.get("powertrain", "<powertrain>"), text=inp.powertrain_toml,
                         name=inp.labels.get("powertrain"))
    opts = JobOptions.model_validate(inp.options)
    # half-shaft torque history from the event's channels, when the powertrain file names them
    torque = half_shaft_torque(inp.event, pt) if inp.event is not None else None
    if torque is None and pt.half_shaft is not None:
        raise InputError(f"{inp.labels.get('powertrain', 'powertrain')}: half_shaft names "
                         "torque channels but the job has no event to take them from")
    res = shake(drive, pt, method=opts.method, init=opts.init, torque=torque,
                progress=progress)
    from vmast.mounts import describe_dynamic

    res.summary.setdefault("dynamic_mounts", describe_dynamic(pt))  # for the job page
    return res, modes(pt)


RAINFLOW_BINS = 32


def _rainflow_plots(forces: ChannelSet, fo: FatigueOptions) -> dict[str, Any]:
    """Per force channel: the range histogram and range × mean matrix (same count as the
    fatigue table: residue and gate from the options)."""
    from vmast.fatigue import rainflow, rainflow_matrix, range_histogram

    out: dict[str, Any] = {}
    for c in forces.channels:
        cycles = rainflow(c.data, residue=fo.residue, gate=fo.gate)
        m = rainflow_matrix(cycles, range_bins=RAINFLOW_BINS, mean_bins=RAINFLOW_BINS)
        out[c.name] = {"units": c.units, "range_edges": m.range_edges.tolist(),
                       "range_counts": range_histogram(cycles, m.range_edges).tolist(),
                       "matrix": m.to_dict()}
    return out


def _fatigue(loads: ChannelSet, event: ChannelSet | None, opts: JobOptions) -> dict[str, Any]:
    from vmast.fatigue import correlate, damage_equivalent_load, fatigue_table

    settings = fatigue_settings(opts.fatigue)
    forces = _force_channels(loads)
    table = fatigue_table(forces, settings)
    for row in table:  # the damage-equivalent load of one pass of the event, N_eq = 1e6
        row["del"] = damage_equivalent_load(row["pseudo_damage"], k=settings.k,
                                            ref=settings.ref, equivalent_cycles=EVENT_N_EQ)
    out: dict[str, Any] = {"settings": opts.fatigue.model_dump(), "table": table,
                           "equivalent_cycles": EVENT_N_EQ,
                           "rainflow": (_rainflow_plots(forces, opts.fatigue)
                                        if opts.outputs == "all" else {})}
    if opts.measured_loads:
        if event is None:
            raise InputError("options.measured_loads needs an event carrying measured loads")
        corr = []
        for sim_name, test_name in opts.measured_loads.items():
            if sim_name not in loads:
                raise ConfigError(f"options.measured_loads: simulated channel {sim_name!r} is not "
                                  f"a load channel (have {', '.join(forces.names)})")
            if test_name not in event:
                raise ConfigError(f"options.measured_loads.{sim_name} = {test_name!r}: no such "
                                  f"channel in the event (have {', '.join(event.names)})")
            c = correlate(loads[sim_name], event[test_name], settings)
            corr.append({**c, "sim_channel": sim_name, "test_channel": test_name})
        out["correlation"] = corr
    return out


def run_pipeline(inp: PipelineInputs, *, progress: Progress | None = None) -> PipelineOutput:
    """Run one job's computation and collect its outputs.

    Parameters
    ----------
    inp : PipelineInputs
    progress : callable(fraction, message), optional
        Overall progress 0–1 of the job.
    """
    if inp.kind == "mount_fit":   # its own options and service module
        from backend.services.mount_fits import run_mount_fit

        if inp.mount_test_csv is None:
            raise InputError("a mount_fit job needs its bushing test (options.mount_test_id)")
        return run_mount_fit(inp.mount_test_csv, inp.labels.get("mount_test", "mount test"),
                             inp.options, progress)
    opts = JobOptions.model_validate(inp.options)
    groups: dict[str, ChannelSet] = {}
    summary: dict[str, Any] = {"kind": inp.kind, "options": opts.model_dump()}
    if inp.kind not in ("drivefile", "shake", "full"):
        raise InputError(f"job kind {inp.kind!r} is not one of drivefile, shake, full")

    drive = inp.drive
    if inp.kind in ("drivefile", "full"):
        hi = 1.0 if inp.kind == "drivefile" else 0.45
        df = _drivefile(inp, _stage(progress, 0.0, hi, "drive file",
                                    "" if inp.kind == "drivefile" else "shaking, fatigue"))
        from vmast.drivefile import drive_with_locations
        # the additional locations ride along: torque rods ([links]) follow them
        drive = drive_with_locations(df)
        groups["drive"] = drive
        for key, cs in (df.arrays or {}).items():
            groups[key] = cs
        summary["drivefile"] = df.report
    if inp.kind in ("shake", "full"):
        if drive is None:
            if inp.event is None:
                raise InputError("a shaking job needs a drive file (a previous job) or an event")
            missing = [c for c in DRIVE_CHANNELS if c not in inp.event]
            if missing:
                raise InputError(f"event {inp.event.name!r} is not a drive file: channels "
                                 f"{', '.join(missing)} are missing (expected A_x … C_z [mm])")
            # plus the chassis points' channels <point>_x … (torque rods, [links]); a shake
            # ignores drive channels it does not use
            extra = [c for c in inp.event.names if c not in DRIVE_CHANNELS
                     and c[-2:] in ("_x", "_y", "_z")]
            drive = inp.event.select(DRIVE_CHANNELS + extra)
            groups["drive"] = drive
        lo = 0.0 if inp.kind == "shake" else 0.45
        res, modal = _shake(drive, inp, _stage(progress, lo, 0.95, "shaking", "fatigue"))
        groups["loads"] = res.loads
        if opts.outputs == "all":
            groups["motion"] = res.motion
        summary["shaking"] = res.summary
        summary["modes"] = modal.to_dict() if hasattr(modal, "to_dict") else modal
        if progress:
            progress(0.96, "fatigue: rainflow counting · then writing results")
        summary["fatigue"] = _fatigue(res.loads, inp.event, opts)
    if progress:
        progress(0.98, "results computed · then writing results")
    return PipelineOutput(groups=groups, summary=summary)
