"""Fatigue: rainflow counting (ASTM E1049-85), pseudo-damage and simulation-vs-test
correlation (thesis 6.2.2). Conventions: ``docs/fatigue.md``.

* :func:`rainflow` — cycles (``range``, ``mean``, ``count``, ``start``, ``end``);
  :func:`reversals`, :func:`rainflow_matrix`, :func:`range_histogram`.
* :func:`pseudo_damage` — ``Σ n · (S / ref)^k``; :class:`FatigueSettings` carries
  ``k, ref, measure, residue, gate`` with every number.
* :func:`fatigue_table` — a row per channel; :func:`correlate` — simulation vs test.
* :func:`load_schedule`, :func:`schedule_damage` — duty-cycle schedules (events × repeats):
  schedule damage, damage-equivalent load (:func:`damage_equivalent_load`) and per-event
  shares per channel; :func:`schedule_ratios` — design vs baseline.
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
from vmast.fatigue.schedule import (
    COMBINES,
    ChannelScheduleDamage,
    Schedule,
    ScheduleEvent,
    ScheduleResult,
    damage_equivalent_load,
    load_schedule,
    schedule_damage,
    schedule_ratios,
)
from vmast.fatigue.settings import MEASURES, RESIDUES, FatigueSettings

__all__ = ["COMBINES", "MEASURES", "RESIDUES", "ChannelScheduleDamage", "FatigueSettings",
           "RainflowMatrix", "RainflowResult", "Schedule", "ScheduleEvent", "ScheduleResult",
           "correlate", "damage_equivalent_load", "damage_of_cycles", "fatigue_table",
           "load_schedule", "pseudo_damage", "rainflow", "rainflow_matrix", "range_histogram",
           "reversals", "schedule_damage", "schedule_ratios"]
