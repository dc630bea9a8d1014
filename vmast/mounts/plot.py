"""The fit plot: |K*| and loss angle against frequency, test data and fitted model, per amplitude.

:func:`fit_figure` returns a Plotly figure as a plain dict (JSON-able, drawn by the CLI's HTML
file and by the dashboard alike).
"""

from __future__ import annotations

import numpy as np

from vmast.mounts.fit import amplitude_groups
from vmast.mounts.model import MountAxisModel

__all__ = ["fit_figure", "model_curves"]

COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
           "#17becf"]


def model_curves(model: MountAxisModel, amplitudes_mm, f_min: float, f_max: float,
                 n: int = 200) -> list[dict]:
    """The model's first-harmonic |K*| [N/mm] and δ [deg] on a log frequency grid per
    amplitude (closed form, see :meth:`MountAxisModel.harmonic_stiffness`)."""
    f = np.geomspace(f_min, f_max, n)
    out = []
    for a in amplitudes_mm:
        K = model.harmonic_stiffness(f, np.full_like(f, a))
        out.append({"amplitude_mm": float(a), "frequency_hz": f.tolist(),
                    "stiffness_n_per_mm": np.abs(K).tolist(),
                    "loss_angle_deg": np.degrees(np.angle(K)).tolist()})
    return out


def fit_figure(report: dict, model: MountAxisModel) -> dict:
    """Plotly figure (dict) of a fit report: two stacked panels sharing a log frequency axis."""
    rows = report["rows"]
    amp = amplitude_groups(np.array([r["amplitude_mm"] for r in rows]))
    levels = np.unique(amp)
    f = np.array([r["frequency_hz"] for r in rows])
    curves = model_curves(model, levels, float(f.min()), float(f.max()))
    data = []
    for i, (a, cv) in enumerate(zip(levels, curves, strict=True)):
        col = COLOURS[i % len(COLOURS)]
        sel = [r for r, la in zip(rows, amp, strict=True) if la == a]
        held = any(r["heldout"] for r in sel)
        name = f"{a:g} mm" + (" (held out)" if held else "")
        for yk, tk, ax in (("stiffness_n_per_mm", "test_stiffness_n_per_mm", "y"),
                           ("loss_angle_deg", "test_loss_angle_deg", "y2")):
            data.append({"type": "scatter", "mode": "markers", "x": [r["frequency_hz"] for r in sel],
                         "y": [r[tk] for r in sel], "name": f"test {name}", "legendgroup": name,
                         "showlegend": ax == "y", "xaxis": "x", "yaxis": ax,
                         "marker": {"color": col, "symbol": "circle-open" if held else "circle",
                                    "size": 8}})
            data.append({"type": "scatter", "mode": "lines", "x": cv["frequency_hz"], "y": cv[yk],
                         "name": f"model {name}", "legendgroup": name, "showlegend": ax == "y",
                         "xaxis": "x", "yaxis": ax,
                         "line": {"color": col, "dash": "dot" if held else "solid"}})
    ov = report.get("errors", {}).get("overall", {})
    title = (f"{report.get('source', '')}: axis {report.get('axis', '')}; fit RMS "
             f"{ov.get('rms_stiffness_error_pct', float('nan')):.2f} % in |K*|, "
             f"{ov.get('rms_loss_angle_error_deg', float('nan')):.2f}° in δ")
    layout = {
        "title": {"text": title, "font": {"size": 14}},
        "margin": {"l": 70, "r": 20, "t": 60, "b": 55},
        "xaxis": {"type": "log", "title": {"text": "frequency [Hz]"}, "anchor": "y2"},
        "yaxis": {"title": {"text": "dynamic stiffness |K*| [N/mm]"}, "domain": [0.55, 1.0]},
        "yaxis2": {"title": {"text": "loss angle δ [deg]"}, "domain": [0.0, 0.45]},
        "legend": {"orientation": "v"},
    }
    return {"data": data, "layout": layout}
