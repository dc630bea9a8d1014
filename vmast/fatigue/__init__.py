"""Fatigue: rainflow counting (ASTM E1049-85), pseudo-damage and simulation-vs-test
correlation (thesis 6.2.2). Conventions: ``docs/fatigue.md``."""

from vmast.fatigue._counting import (
    RainflowMatrix,
    RainflowResult,
    rainflow,
    rainflow_matrix,
    range_histogram,
    reversals,
)

__all__ = ["RainflowMatrix", "RainflowResult", "rainflow", "rainflow_matrix",
           "range_histogram", "reversals"]
