"""Measurement faults with known ground truth, injected into a synthetic event.

:func:`inject_faults` adds the faults :mod:`vmast.quality` must find: spikes of 5–20 σ
(one sample), drop-outs of 5–200 ms (exact zeros or a held value), clipping at 90 % of the
channel's peak and an offset step, at random places on random channels, never two on one
stretch of one channel. The returned :class:`InjectedFault` rows are the truth that the
quality tests and ``bench/bench_quality.py`` score recall against.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from vmast.io.channel import Channel, ChannelSet

__all__ = ["InjectedFault", "FaultyEvent", "inject_faults"]


@dataclass(frozen=True)
class InjectedFault:
    """One injected fault: ``channel``, ``kind`` (spike, dropout, clipping, offset_jump),
    samples ``start`` to ``stop`` (exclusive), ``size`` (σ multiple for spikes, duration [s]
    for drop-outs, clip level [units] for clipping, step [units] for offset jumps)."""

    channel: str
    kind: str
    start: int
    stop: int
    size: float

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class FaultyEvent:
    """``event`` with the faults in ``faults``; ``clean`` is the event without them."""

    event: ChannelSet
    clean: ChannelSet
    faults: tuple[InjectedFault, ...]


def inject_faults(event: ChannelSet, *, seed: int = 0, spikes: int = 10, dropouts: int = 6,
                  clipping: int = 1, offset_steps: int = 1,
                  spike_sigma: tuple[float, float] = (5.0, 20.0),
                  dropout_s: tuple[float, float] = (0.005, 0.200),
                  clip_fraction: float = 0.9, step_sigma: float = 1.0,
                  max_dropout_s: float | None = None, margin_s: float = 1.0) -> FaultyEvent:
    """Inject spikes, drop-outs, clipping and offset steps into ``event``.

    Parameters
    ----------
    event : ChannelSet
        Fault-free channels (any units).
    seed : int
    spikes, dropouts, clipping, offset_steps : int
        How many of each (clipping and offset steps go on distinct channels).
    spike_sigma : (low, high)
        Spike height, uniformly drawn, in standard deviations of the channel [-].
    dropout_s : (low, high) [s]
        Drop-out length, log-uniformly drawn (at least one... rounded up to whole samples).
    clip_fraction : float
        Clipping level as a fraction of the channel's peak |x| (both signs) [-].
    step_sigma : float
        Offset step in standard deviations of the channel, from a random time to the end [-].
    max_dropout_s : float, optional
        Cap on the drop-out length (e.g. 0.020 to test repair) [s].
    margin_s : float
        No fault closer than this to another fault on the same channel or to the ends [s].
    """
    rng = np.random.default_rng(seed)
    chans = list(event.channels)
    names = [c.name for c in chans]
    data = {c.name: c.data.copy() for c in chans}
    dt = chans[0].dt
    n = chans[0].n
    margin = int(round(margin_s / dt))
    taken: dict[str, list[tuple[int, int]]] = {nm: [] for nm in names}
    faults: list[InjectedFault] = []

    def place(name: str, length: int) -> int | None:
        for _ in range(200):
            a = int(rng.integers(margin, max(margin + 1, n - margin - length)))
            if all(a + length + margin <= s or a >= e + margin for s, e in taken[name]):
                taken[name].append((a, a + length))
                return a
        return None

    sig = {nm: float(np.std(data[nm])) for nm in names}
    order = list(rng.permutation(len(names)))
    for j in range(clipping):
        nm = names[order[j % len(names)]]
        x = data[nm]
        level = clip_fraction * float(np.max(np.abs(x)))
        over = np.flatnonzero(np.abs(x) > level)
        np.clip(x, -level, level, out=x)
        if over.size:
            faults.append(InjectedFault(nm, "clipping", int(over[0]), int(over[-1]) + 1, level))
            taken[nm].append((int(over[0]), int(over[-1]) + 1))
    for j in range(offset_steps):
        nm = names[order[(clipping + j) % len(names)]]
        a = place(nm, 1)
        if a is None:
            continue
        step = step_sigma * sig[nm] * (1 if rng.random() < 0.5 else -1)
        data[nm][a:] += step
        faults.append(InjectedFault(nm, "offset_jump", a, a + 1, step))
        taken[nm][-1] = (a, n)   # nothing else after the step on this channel
    for _ in range(spikes):
        nm = names[int(rng.integers(len(names)))]
        a = place(nm, 1)
        if a is None:
            continue
        k = float(rng.uniform(*spike_sigma))
        data[nm][a] += k * sig[nm] * (1 if rng.random() < 0.5 else -1)
        faults.append(InjectedFault(nm, "spike", a, a + 1, k))
    lo, hi = dropout_s
    if max_dropout_s is not None:
        hi = min(hi, max_dropout_s)
    for _ in range(dropouts):
        nm = names[int(rng.integers(len(names)))]
        dur = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        length = max(3, int(np.ceil(dur / dt)))
        if max_dropout_s is not None:
            length = min(length, int(np.floor(max_dropout_s / dt + 1e-9)))
        a = place(nm, length)
        if a is None:
            continue
        x = data[nm]
        x[a:a + length] = 0.0 if rng.random() < 0.5 else x[a - 1]
        faults.append(InjectedFault(nm, "dropout", a, a + length, length * dt))
    out = [Channel(name=c.name, units=c.units, dt=c.dt, data=data[c.name], t0=c.t0,
                   meta=dict(c.meta)) for c in chans]
    faults.sort(key=lambda f: (f.channel, f.start))
    return FaultyEvent(event=ChannelSet(out, name=event.name), clean=event, faults=tuple(faults))


def score_flags(faults: tuple[InjectedFault, ...] | list[InjectedFault], flags, *, fs_hz: float,
                offset_tolerance_s: float = 0.5) -> dict:
    """Recall and false flags of quality flags against the injected truth.

    A fault is found when a flag of the same kind (a drop-out may also be reported as
    clipping when it holds the extreme value) on the same channel overlaps its samples
    (offset jumps: within ``offset_tolerance_s`` of the step). A flag that overlaps no
    injected fault (same tolerance) is a false flag.

    Returns ``{"faults", "found", "recall", "false_flags", "missed": [InjectedFault]}``.
    """
    tol = int(round(offset_tolerance_s * fs_hz))
    fl = list(flags)

    def overlaps(f: InjectedFault, g, pad: int) -> bool:
        a, b = g.start_index, g.start_index + g.samples
        return g.channel == f.channel and a <= f.stop - 1 + pad and b - 1 >= f.start - pad

    def matches(f: InjectedFault, g) -> bool:
        kinds = {f.kind} | ({"clipping"} if f.kind == "dropout" else set())
        return g.kind in kinds and overlaps(f, g, tol if f.kind == "offset_jump" else 0)

    missed = [f for f in faults if not any(matches(f, g) for g in fl)]
    false = [g for g in fl if not any(overlaps(f, g, tol if f.kind == "offset_jump" else 1)
                                      for f in faults)]
    n = len(faults)
    return {"faults": n, "found": n - len(missed), "recall": (n - len(missed)) / n if n else 1.0,
            "false_flags": len(false), "missed": missed, "false": false}
