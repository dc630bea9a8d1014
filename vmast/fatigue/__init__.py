"""Fatigue: rainflow counting (ASTM E1049-85), pseudo-damage and simulation-vs-test
correlation (thesis 6.2.2). Conventions: ``docs/fatigue.md``.

* :func:`rainflow` — cycles (``range``, ``mean``, ``count``, ``start``, ``end``);
  :func:`reversals`, :func:`rainflow_matrix`, :func:`range_histogram`.
* :func:`pseudo_damage` — ``Σ n · (S / ref)^k``; :class:`FatigueSettings` carries
  ``k, ref, measure, residue, gate`` with every number.
* :func:`fatigue_table` — a row per channel; :func:`correlate` — simulation vs test.
"""

import vmast._numba_cache  # noqa: F401  (before the kernels: their persistent cache)
from vmast.fatigue._counting import (
    RainflowMatrix,
    RainflowResult,
    rainflow,
    rainflow_matrix,
    range_histogram,
    reversals,
)
from vmast.fatigue.correlation import correlate
from vmast.fatigue.damage import damage_of_cycles, fatigue_table, pseudo_damage
from vmast.fatigue.settings import MEASURES, RESIDUES, FatigueSettings

__all__ = ["MEASURES", "RESIDUES", "FatigueSettings", "RainflowMatrix", "RainflowResult",
           "correlate", "damage_of_cycles", "fatigue_table", "pseudo_damage", "rainflow",
           "rainflow_matrix", "range_histogram", "reversals"]
