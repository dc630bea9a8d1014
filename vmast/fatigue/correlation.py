"""Correlation of a simulated and a measured channel (thesis 6.2.2).

Policy for channels that do not share a time base (also in ``docs/fatigue.md``):

* **Rates.** Equal rates (relative difference ≤ 1e-6) are required unless
  ``resample=True``; then the *test* channel is resampled to the simulation's rate with
  :func:`scipy.signal.resample_poly` (polyphase, anti-aliasing FIR), which needs a rate ratio
  ``p/q`` with ``q <= 1000`` matching to 1e-6. Without it a rate mismatch is an
  :class:`~vmast.errors.InputError`.
* **Lengths / start times.** Everything — fatigue numbers, statistics, sample-wise errors,
  PSDs, histograms — is computed over the common time span (start times ``t0`` are
  honoured, rounded to the nearest sample), so the ratios compare equal durations. A
  trimmed channel is reported in ``warnings``; no overlap of at least two samples is an
  error.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from vmast.errors import InputError
from vmast.fatigue._counting import _as_signal, range_histogram
from vmast.fatigue.damage import channel_summary
from vmast.fatigue.settings import FatigueSettings, as_settings

__all__ = ["correlate"]

_RATE_RTOL = 1e-6


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or b == 0.0:
        return None
    return float(a / b)


def _label(ch, role: str) -> str:
    src = ch.meta.get("source") if isinstance(getattr(ch, "meta", None), dict) else None
    return f"{role} channel {ch.name!r}" + (f" ({src})" if src else "")


def _resample(x: np.ndarray, fs_from: float, fs_to: float, label: str) -> np.ndarray:
    from scipy import signal as sps  # imported here: keeps `import vmast.fatigue` light

    frac = Fraction(fs_to / fs_from).limit_denominator(1000)
    p, q = frac.numerator, frac.denominator
    if p == 0 or abs(fs_from * p / q - fs_to) > _RATE_RTOL * fs_to:
        raise InputError(f"{label}: cannot resample {fs_from:g} Hz to {fs_to:g} Hz "
                         f"(no ratio p/q with q <= 1000 matches)")
    return sps.resample_poly(x, p, q)


def correlate(sim, test, settings: FatigueSettings | dict | None = None, *,
              resample: bool = False, nperseg: int | None = None, bins: int = 32) -> dict:
    """Compare a simulated channel with a measured one.

    Parameters
    ----------
    sim, test : Channel
        Simulated and measured time histories, in the same units (e.g. mount force [N]).
    settings : FatigueSettings or dict, optional
        Fatigue settings for both; default :class:`FatigueSettings` ``()``.
    resample : bool, optional
        Resample ``test`` to the rate of ``sim`` when the rates differ (else an error).
    nperseg : int, optional
        Welch segment length [samples]; default ``min(n, 1024)``.
    bins : int, optional
        Number of range bins of the rainflow-histogram overlay. Default 32.

    Returns
    -------
    dict
        JSON-able (``None`` where a ratio is undefined because its denominator is 0):

        * ``sim``, ``test`` — fatigue rows (``channel, units, cycles, max_range,
          pseudo_damage, rms, max, min, mean, n_samples``) over the compared span;
        * ``ratios`` — sim / test of ``pseudo_damage``, ``rms``, ``max``, ``min``,
          ``max_range``, also flat as ``pseudo_damage_ratio``, ``rms_ratio``, … for tables;
          ``pseudo_damage_error`` = ratio − 1 (thesis: "within 50 %");
        * ``nrmse`` — ``RMS(sim − test) / RMS(test)`` [-]; ``rmse`` [units];
        * ``correlation`` — Pearson coefficient (``None`` if a channel is constant);
        * ``psd`` — ``frequency_hz``, ``sim``, ``test`` [units²/Hz] (Welch, Hann);
        * ``histogram`` — ``range_edges`` [units], ``sim_counts``, ``test_counts`` per
          range bin and ``sim_exceedance``, ``test_exceedance`` (cycles with range ≥ the
          bin's lower edge);
        * ``alignment`` — ``fs_hz``, ``n_samples``, ``duration_s``, ``t0_s``,
          ``resampled``, ``sim_offset``, ``test_offset`` [samples];
        * ``settings``, ``warnings``.

    Raises
    ------
    InputError
        Non-finite samples, different rates without ``resample``, no common time span.
    """
    s = as_settings(settings)
    for ch, role in ((sim, "simulated"), (test, "test")):
        if not (hasattr(ch, "data") and hasattr(ch, "dt") and hasattr(ch, "name")):
            raise InputError(f"correlate: the {role} signal must be a Channel, "
                             f"got {type(ch).__name__}")
    ls, lt = _label(sim, "simulated"), _label(test, "test")
    xs, _ = _as_signal(sim.data, ls)
    xt, _ = _as_signal(test.data, lt)
    warnings: list[str] = []
    if sim.units != test.units:
        warnings.append(f"units differ: {ls} in {sim.units!r}, {lt} in {test.units!r}; "
                        "ratios assume the same units")

    dt = float(sim.dt)
    resampled = False
    if abs(test.dt - sim.dt) > _RATE_RTOL * sim.dt:
        if not resample:
            raise InputError(f"{ls} is sampled at {sim.fs:g} Hz but {lt} at {test.fs:g} Hz; "
                             "pass resample=True (vmast fatigue --resample) to resample the "
                             "test channel to the simulation's rate")
        xt = _resample(xt, test.fs, sim.fs, lt)
        resampled = True
        warnings.append(f"{lt} resampled from {test.fs:g} Hz to {sim.fs:g} Hz")

    # common time span
    t0 = max(sim.t0, test.t0)
    off_s = int(round((t0 - sim.t0) / dt))
    off_t = int(round((t0 - test.t0) / dt))
    n = min(xs.size - off_s, xt.size - off_t)
    if n < 2:
        raise InputError(f"{ls} ({xs.size} samples from t0={sim.t0:g} s) and {lt} "
                         f"({xt.size} samples from t0={test.t0:g} s) have no common time span "
                         "of at least two samples")
    for arr, off, lab in ((xs, off_s, ls), (xt, off_t, lt)):
        if off or arr.size - off != n:
            warnings.append(f"{lab} trimmed to the common span: samples {off}..{off + n - 1} "
                            f"of {arr.size}")
    a = xs[off_s:off_s + n]
    b = xt[off_t:off_t + n]

    row_s, cyc_s = channel_summary(a, s, name=sim.name, units=sim.units, where=ls)
    row_t, cyc_t = channel_summary(b, s, name=test.name, units=test.units, where=lt)

    ratios = {key: _ratio(row_s[key], row_t[key])
              for key in ("pseudo_damage", "rms", "max", "min", "max_range")}
    pd_ratio = ratios["pseudo_damage"]

    err = a - b
    rmse = float(np.sqrt(np.mean(err * err)))
    sa, sb = float(a.std()), float(b.std())
    corr = float(np.corrcoef(a, b)[0, 1]) if sa > 0.0 and sb > 0.0 else None

    from scipy import signal as sps

    seg = int(min(n, nperseg if nperseg is not None else 1024))
    if seg < 2:
        raise InputError(f"nperseg must be >= 2, got {nperseg!r}")
    f, p_s = sps.welch(a, fs=1.0 / dt, nperseg=seg)
    _, p_t = sps.welch(b, fs=1.0 / dt, nperseg=seg)

    if int(bins) < 1:
        raise InputError(f"bins must be >= 1, got {bins!r}")
    top = max(cyc_s.max_range, cyc_t.max_range) or 1.0
    edges = np.linspace(0.0, top, int(bins) + 1)
    h_s = range_histogram(cyc_s, edges)
    h_t = range_histogram(cyc_t, edges)

    return {
        "sim": row_s,
        "test": row_t,
        "ratios": ratios,
        **{f"{key}_ratio": v for key, v in ratios.items()},
        "pseudo_damage_error": None if pd_ratio is None else pd_ratio - 1.0,
        "nrmse": _ratio(rmse, row_t["rms"]),
        "rmse": rmse,
        "correlation": corr,
        "psd": {"frequency_hz": f.tolist(), "sim": p_s.tolist(), "test": p_t.tolist(),
                "units": f"{sim.units}^2/Hz" if sim.units else "1/Hz", "nperseg": seg},
        "histogram": {"range_edges": edges.tolist(), "sim_counts": h_s.tolist(),
                      "test_counts": h_t.tolist(),
                      "sim_exceedance": np.cumsum(h_s[::-1])[::-1].tolist(),
                      "test_exceedance": np.cumsum(h_t[::-1])[::-1].tolist(),
                      "units": sim.units},
        "alignment": {"fs_hz": 1.0 / dt, "n_samples": int(n), "duration_s": n * dt,
                      "t0_s": float(t0), "resampled": resampled, "sim_offset": off_s,
                      "test_offset": off_t},
        "settings": s.to_dict(),
        "warnings": warnings,
    }
