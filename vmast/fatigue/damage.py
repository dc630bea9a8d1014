"""Pseudo-damage ("fatigue number", thesis 6.2.2) and the per-channel fatigue table."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from vmast.errors import ConfigError, InputError
from vmast.fatigue import _kernels as K
from vmast.fatigue._counting import RainflowResult, _as_signal, rainflow
from vmast.fatigue.settings import FatigueSettings, as_settings

__all__ = ["pseudo_damage", "damage_of_cycles", "fatigue_table", "channel_summary"]


def damage_of_cycles(cycles: RainflowResult, *, k: float = 5.0, ref: float = 1.0,
                     measure: str = "range") -> float:
    """Pseudo-damage ``Σ count · (S / ref)^k`` of already counted cycles.

    Parameters
    ----------
    cycles : RainflowResult
        From :func:`vmast.fatigue.rainflow`.
    k : float, optional [-]
        S–N exponent, > 0. Default 5.
    ref : float, optional [units of the signal]
        Reference, > 0. Default 1.
    measure : {"range", "amplitude"}, optional
        ``S`` is the cycle range, or the amplitude = range / 2. Default ``"range"``.

    Returns
    -------
    float [-]
        Validated as in :class:`FatigueSettings`; an overflow is a ``ConfigError``.
    """
    s = FatigueSettings(k=k, ref=ref, measure=measure, residue=cycles.residue, gate=cycles.gate)
    scale = (0.5 if s.measure == "amplitude" else 1.0) / s.ref
    d = float(K.damage_sum_kernel(cycles.range, cycles.count, scale, s.k))
    if not np.isfinite(d):
        raise ConfigError(f"pseudo-damage overflows (largest range {cycles.max_range:g}, "
                          f"k={s.k:g}, ref={s.ref:g}): use a larger ref, e.g. of the order of "
                          "the largest range")
    return d


def pseudo_damage(x, *, k: float = 5.0, ref: float = 1.0, measure: str = "range",
                  residue: str = "half", gate: float = 0.0):
    """Pseudo-damage of a time history: ``D = Σ n_j · (S_j / ref)^k``.

    Parameters
    ----------
    x : (n_samples,) or (n_samples, n_channels) array_like, or Channel [any unit]
        Time history (time on axis 0); finite.
    k : float, optional [-]
        S–N exponent, > 0. Default 5.
    ref : float, optional [units of ``x``]
        Reference, > 0. Default 1.
    measure : {"range", "amplitude"}, optional
        ``S_j`` is the cycle range, or the amplitude = range / 2. Default ``"range"``.
    residue : {"half", "repeat"}, optional
        Rainflow residue rule (see :func:`vmast.fatigue.rainflow`). Default ``"half"``.
    gate : float, optional [units of ``x``]
        Hysteresis gate. Default 0.

    Returns
    -------
    float, or (n_channels,) ndarray for 2-D input [-]
        0 for a history without cycles (constant, or fewer than two samples).

    Examples
    --------
    >>> pseudo_damage([-2, 1, -3, 5, -1, 3, -4, 4, -2], k=5.0)
    67838.0
    >>> pseudo_damage([-2, 1, -3, 5, -1, 3, -4, 4, -2], k=5.0, measure="amplitude")
    2119.9375
    """
    s = FatigueSettings(k=k, ref=ref, measure=measure, residue=residue, gate=gate)
    if getattr(x, "ndim", None) is None and not hasattr(x, "data"):
        x = np.asarray(x, dtype=np.float64)
    if getattr(x, "ndim", 1) == 2:
        arr = np.asarray(x, dtype=np.float64)
        return np.array([pseudo_damage(arr[:, j], **s.to_dict()) for j in range(arr.shape[1])])
    cyc = rainflow(x, residue=s.residue, gate=s.gate)
    return damage_of_cycles(cyc, k=s.k, ref=s.ref, measure=s.measure)


def _stats(arr: np.ndarray) -> dict[str, float | None]:
    if arr.size == 0:
        return {"rms": None, "max": None, "min": None, "mean": None}
    return {"rms": float(np.sqrt(np.mean(arr * arr))), "max": float(arr.max()),
            "min": float(arr.min()), "mean": float(arr.mean())}


def channel_summary(data, settings: FatigueSettings, *, name: str = "", units: str = "",
                    where: str | None = None) -> tuple[dict, RainflowResult]:
    """Fatigue row of one signal and its cycles (used by :func:`fatigue_table` and
    :func:`vmast.fatigue.correlate`)."""
    arr, _ = _as_signal(data, where or f"channel {name!r}")
    cyc = rainflow(arr, residue=settings.residue, gate=settings.gate)
    row = {
        "channel": name,
        "units": units,
        "cycles": cyc.total_count,
        "max_range": cyc.max_range,
        "pseudo_damage": damage_of_cycles(cyc, k=settings.k, ref=settings.ref,
                                          measure=settings.measure),
        **_stats(arr),
        "n_samples": int(arr.size),
    }
    return row, cyc


def fatigue_table(channels, settings: FatigueSettings | dict | None = None) -> list[dict]:
    """Fatigue numbers per channel (a thesis Table 6.5 row each).

    Parameters
    ----------
    channels : ChannelSet, Channel or iterable of Channel
        Time histories, e.g. mount forces ``F_<m>_<axis>`` [N].
    settings : FatigueSettings or dict, optional
        Default :class:`FatigueSettings` ``()`` (k = 5, ref = 1, range, half, gate 0).

    Returns
    -------
    list of dict
        Per channel, JSON-able: ``channel``, ``units``, ``cycles`` (half cycles count ½),
        ``max_range`` [units], ``pseudo_damage`` [-], ``rms``, ``max``, ``min``, ``mean``
        [units], ``n_samples``, ``duration_s`` [s] and ``settings`` (the dict of
        :meth:`FatigueSettings.to_dict`, with ``ref`` and ``gate`` in the channel's units).

    Raises
    ------
    InputError
        A channel with NaN / infinite samples (naming it), or something that is not a
        channel.
    """
    s = as_settings(settings)
    if hasattr(channels, "channels") and hasattr(channels, "names"):
        chans: Iterable = channels.channels
    elif hasattr(channels, "data") and hasattr(channels, "dt"):
        chans = [channels]
    else:
        chans = list(channels)
    rows = []
    for ch in chans:
        if not (hasattr(ch, "data") and hasattr(ch, "dt") and hasattr(ch, "name")):
            raise InputError(f"fatigue_table takes Channel objects, got {type(ch).__name__}")
        src = ch.meta.get("source") if isinstance(getattr(ch, "meta", None), dict) else None
        where = f"{src}: channel {ch.name!r}" if src else f"channel {ch.name!r}"
        row, _ = channel_summary(ch.data, s, name=ch.name, units=ch.units, where=where)
        row["duration_s"] = float(ch.n * ch.dt)
        row["settings"] = s.to_dict()
        rows.append(row)
    return rows
