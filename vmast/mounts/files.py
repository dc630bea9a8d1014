"""Mount files and powertrain designs: reading the axis models of either, and inserting a fitted
mount fragment into a powertrain.

A *mount file* is what ``vmast mount fit`` writes: ``[mounts.<m>.dynamic.<axis>]``,
``[mounts.<m>.hydro.<axis>]`` and ``[mounts.<m>.static.<axis>]`` (static rate and viscous
damping of the fitted axis). A full powertrain file is accepted wherever a mount file is.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from vmast.config import load_powertrain
from vmast.config._base import load_model, read_toml, source_label
from vmast.config.dynamic import MountFileConfig
from vmast.errors import ConfigError
from vmast.mounts.model import AXES, MountAxisModel, axis_model

__all__ = ["load_mount_axes", "insert_mount_fragment"]


def load_mount_axes(source: str | Path | dict[str, Any], *, text: str | None = None,
                    name: str | None = None) -> dict[str, dict[str, MountAxisModel]]:
    """Per mount and axis the :class:`MountAxisModel` of a mount file or a powertrain file."""
    label = source_label(source, kind="mount", name=name)
    data = read_toml(source, kind="mount", text=text, label=label)
    if "mass_kg" in data or "inertia_kg_mm2" in data:
        pt = load_powertrain(data, name=label)
        return {m: {a: axis_model(b, a) for a in AXES} for m, b in pt.mounts.items()}
    mf = load_model(MountFileConfig, data, kind="mount", name=label)
    out: dict[str, dict[str, MountAxisModel]] = {}
    for m, frag in mf.mounts.items():
        out[m] = {}
        for i, a in enumerate(AXES):
            st = frag.static.get(a)
            k = st.stiffness_n_per_mm if st else frag.stiffness_n_per_mm[i]
            c = st.damping_n_s_per_mm if st else frag.damping_n_s_per_mm[i]
            out[m][a] = MountAxisModel.from_tables(static_rate_n_per_mm=k, damping_n_s_per_mm=c,
                                                   dynamic=frag.dynamic.get(a),
                                                   hydro=frag.hydro.get(a))
    return out


def insert_mount_fragment(powertrain: dict[str, Any], fragment: dict[str, Any], *,
                          source: str = "<powertrain>") -> tuple[dict[str, Any], list[str]]:
    """A copy of the powertrain dict with a mount fragment's axes put in.

    For each ``mounts.<m>.<table>.<axis>`` of the fragment: the axis's ``dynamic`` and
    ``hydro`` tables are replaced by the fragment's (removed when the fragment has none for a
    fitted axis), and ``static.<axis>`` sets ``stiffness_n_per_mm[axis]`` and
    ``damping_n_s_per_mm[axis]`` — unless the axis has a force–deflection curve, which is
    kept (the fitted static rate is then only reported). Returns the new dict (validated as a
    powertrain) and a list of what changed, for the design's history.
    """
    try:
        frag = MountFileConfig.model_validate(fragment)
    except Exception as e:  # pydantic ValidationError: named by load_model's formatter
        raise ConfigError(f"mount fragment: {e}") from None
    pt = copy.deepcopy(powertrain)
    mounts = pt.get("mounts") or {}
    changes: list[str] = []
    for m, fm in frag.mounts.items():
        if m not in mounts:
            raise ConfigError(f"{source}: the powertrain has no mount {m!r} (mounts: "
                              f"{', '.join(mounts) or 'none'}) to put the fitted model in")
        b = mounts[m]
        axes = set(fm.static) | set(fm.dynamic) | set(fm.hydro)
        for a in sorted(axes, key=AXES.index):
            i = AXES.index(a)
            for tab, src in (("dynamic", fm.dynamic), ("hydro", fm.hydro)):
                cur = dict(b.get(tab) or {})
                if a in src:
                    cur[a] = src[a].model_dump(mode="json")
                    changes.append(f"mounts.{m}.{tab}.{a} set")
                elif a in cur:
                    del cur[a]
                    changes.append(f"mounts.{m}.{tab}.{a} removed")
                if cur:
                    b[tab] = cur
                else:
                    b.pop(tab, None)
            st = fm.static.get(a)
            if st is not None:
                if a in (b.get("curve") or {}):
                    changes.append(f"mounts.{m}.curve.{a} kept (fitted static rate "
                                   f"{st.stiffness_n_per_mm:.4g} N/mm not applied)")
                else:
                    k = list(b.get("stiffness_n_per_mm", [0.0, 0.0, 0.0]))
                    k[i] = st.stiffness_n_per_mm
                    b["stiffness_n_per_mm"] = k
                    changes.append(f"mounts.{m}.stiffness_n_per_mm[{a}] = "
                                   f"{st.stiffness_n_per_mm:.6g}")
                c = list(b.get("damping_n_s_per_mm", [0.0, 0.0, 0.0]))
                c[i] = st.damping_n_s_per_mm
                b["damping_n_s_per_mm"] = c
    load_powertrain(pt, name=source)   # the result must be a valid powertrain
    return pt, changes
