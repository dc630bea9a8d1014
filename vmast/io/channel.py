"""Time-history containers: :class:`Channel` and :class:`ChannelSet`.

A :class:`Channel` is one equally sampled signal with a name, units, sample interval
``dt`` [s], start time ``t0`` [s] and float64 ``data``. A :class:`ChannelSet` is an
ordered set of channels sharing one sample interval and length (an event, a drive file,
a set of loads), with lookup by name.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np

from vmast.errors import InputError

__all__ = ["Channel", "ChannelSet"]


def _check_dt(dt: float, where: str) -> float:
    dt = float(dt)
    if not math.isfinite(dt) or dt <= 0.0:
        raise InputError(f"{where}: sample interval must be positive and finite, got dt={dt!r}")
    return dt


@dataclass(eq=False)
class Channel:
    """One equally sampled time history.

    Parameters
    ----------
    name : str
        Channel name (title), e.g. ``"A_x"`` or ``"009 LHF Wheel Fore/A"``.
    units : str
        Engineering units of ``data``, e.g. ``"g"``, ``"mm"``, ``"N"``.
    dt : float
        Sample interval [s]; positive and finite.
    data : (n_samples,) array_like
        Samples, stored as a 1-D float64 array.
    t0 : float, optional
        Time of the first sample [s]. Default 0.
    meta : dict, optional
        Free-form metadata (source file, channel id, header fields, ...).
    """

    name: str
    units: str
    dt: float
    data: np.ndarray
    t0: float = 0.0
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.name = str(self.name)
        self.units = str(self.units)
        self.dt = _check_dt(self.dt, f"channel {self.name!r}")
        self.t0 = float(self.t0)
        if not math.isfinite(self.t0):
            raise InputError(f"channel {self.name!r}: start time must be finite, got t0={self.t0!r}")
        arr = np.asarray(self.data, dtype=np.float64)
        if arr.ndim != 1:
            raise InputError(
                f"channel {self.name!r}: data must be 1-D, got an array of shape {arr.shape}"
            )
        self.data = np.ascontiguousarray(arr)

    # -- derived quantities -------------------------------------------------
    @property
    def fs(self) -> float:
        """Sample rate [Hz]."""
        return 1.0 / self.dt

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.data.shape[0])

    def __len__(self) -> int:
        return self.n

    @property
    def duration(self) -> float:
        """Record length ``n * dt`` [s]."""
        return self.n * self.dt

    @property
    def time(self) -> np.ndarray:
        """Sample times ``t0 + k dt`` [s]."""
        return self.t0 + self.dt * np.arange(self.n)

    def stats(self) -> dict[str, float]:
        """Mean, standard deviation (N−1 divisor), min, max and RMS of the data."""
        d = self.data
        if d.size == 0:
            nan = float("nan")
            return {"mean": nan, "std": nan, "min": nan, "max": nan, "rms": nan}
        return {
            "mean": float(d.mean()),
            "std": float(d.std(ddof=1)) if d.size > 1 else 0.0,
            "min": float(d.min()),
            "max": float(d.max()),
            "rms": float(np.sqrt(np.mean(d * d))),
        }

    def check_finite(self, where: str | None = None) -> Channel:
        """Raise :class:`InputError` naming the channel if any sample is NaN or infinite."""
        bad = ~np.isfinite(self.data)
        if bad.any():
            k = int(np.argmax(bad))
            src = where or self.meta.get("source") or ""
            pre = f"{src}: " if src else ""
            raise InputError(
                f"{pre}channel {self.name!r} has {int(bad.sum())} non-finite sample(s), "
                f"the first at index {k} (value {float(self.data[k])})"
            )
        return self

    def with_data(self, data: np.ndarray, *, name: str | None = None,
                  units: str | None = None) -> Channel:
        """A copy with new data (same dt, t0, meta), optionally renamed / new units."""
        return Channel(name=self.name if name is None else name,
                       units=self.units if units is None else units,
                       dt=self.dt, data=data, t0=self.t0, meta=dict(self.meta))

    def __repr__(self) -> str:
        return (f"Channel(name={self.name!r}, units={self.units!r}, dt={self.dt!r}, "
                f"n={self.n}, t0={self.t0!r})")


class ChannelSet(Mapping[str, Channel]):
    """An ordered set of channels with one sample interval and one length.

    Parameters
    ----------
    channels : iterable of Channel
        Channels in order; names must be unique.
    name : str, optional
        Name of the set (the event or drive-file name).
    rtol : float, optional
        Relative tolerance when comparing sample intervals (float32 headers round dt).

    Lookup by name: ``cs["A_x"]``; ``cs.names``; ``cs.to_array(names)`` gives an
    ``(n_samples, n_channels)`` array with time on axis 0.
    """

    def __init__(self, channels: Iterable[Channel], *, name: str = "",
                 rtol: float = 1e-6, meta: dict | None = None) -> None:
        chans = list(channels)
        self.name = str(name)
        self.meta: dict = dict(meta or {})
        self._by_name: dict[str, Channel] = {}
        for ch in chans:
            if not isinstance(ch, Channel):
                raise TypeError(f"ChannelSet takes Channel objects, got {type(ch).__name__}")
            if ch.name in self._by_name:
                raise InputError(f"{self._where()}channel {ch.name!r} appears more than once")
            self._by_name[ch.name] = ch
        if chans:
            first = chans[0]
            for ch in chans[1:]:
                if abs(ch.dt - first.dt) > rtol * first.dt:
                    raise InputError(
                        f"{self._where()}channel {ch.name!r} is sampled at {ch.fs:g} Hz but "
                        f"{first.name!r} at {first.fs:g} Hz: all channels must share one rate"
                    )
                if ch.n != first.n:
                    raise InputError(
                        f"{self._where()}channel {ch.name!r} has {ch.n} samples but "
                        f"{first.name!r} has {first.n}: all channels must have the same length"
                    )

    def _where(self) -> str:
        return f"{self.name}: " if self.name else ""

    # Mapping protocol ------------------------------------------------------
    def __getitem__(self, key: str) -> Channel:
        try:
            return self._by_name[key]
        except KeyError:
            raise InputError(
                f"{self._where()}no channel named {key!r}; available: {', '.join(self.names) or 'none'}"
            ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._by_name)

    def __len__(self) -> int:
        return len(self._by_name)

    def __contains__(self, key: object) -> bool:
        return key in self._by_name

    # ------------------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        return list(self._by_name)

    @property
    def channels(self) -> list[Channel]:
        return list(self._by_name.values())

    def _first(self) -> Channel:
        if not self._by_name:
            raise InputError(f"{self._where()}the channel set is empty")
        return next(iter(self._by_name.values()))

    @property
    def dt(self) -> float:
        """Common sample interval [s]."""
        return self._first().dt

    @property
    def fs(self) -> float:
        """Common sample rate [Hz]."""
        return 1.0 / self.dt

    @property
    def n(self) -> int:
        """Common number of samples."""
        return self._first().n

    @property
    def t0(self) -> float:
        return self._first().t0

    @property
    def duration(self) -> float:
        return self.n * self.dt

    def to_array(self, names: Iterable[str] | None = None) -> np.ndarray:
        """Data as an ``(n_samples, n_channels)`` float64 array, in ``names`` order."""
        sel = self.names if names is None else list(names)
        if not sel:
            return np.empty((self.n if self._by_name else 0, 0))
        return np.column_stack([self[k].data for k in sel])

    @classmethod
    def from_array(cls, data: np.ndarray, names: Iterable[str], units: str | Iterable[str],
                   dt: float, *, t0: float = 0.0, name: str = "",
                   meta: dict | None = None) -> ChannelSet:
        """Build a set from an ``(n_samples, n_channels)`` array."""
        arr = np.asarray(data, dtype=np.float64)
        names = list(names)
        if arr.ndim != 2 or arr.shape[1] != len(names):
            raise InputError(
                f"{name + ': ' if name else ''}array of shape {arr.shape} does not match "
                f"{len(names)} channel names"
            )
        unit_list = [units] * len(names) if isinstance(units, str) else list(units)
        if len(unit_list) != len(names):
            raise InputError(f"{name + ': ' if name else ''}{len(unit_list)} units for {len(names)} channels")
        return cls([Channel(name=k, units=u, dt=dt, data=arr[:, i], t0=t0)
                    for i, (k, u) in enumerate(zip(names, unit_list, strict=True))],
                   name=name, meta=meta)

    def select(self, names: Iterable[str]) -> ChannelSet:
        """A new set holding only ``names`` (in that order)."""
        return ChannelSet([self[k] for k in names], name=self.name, meta=dict(self.meta))

    def __repr__(self) -> str:
        if not self._by_name:
            return f"ChannelSet(name={self.name!r}, empty)"
        return (f"ChannelSet(name={self.name!r}, channels={self.names}, fs={self.fs:g} Hz, "
                f"n={self.n})")
