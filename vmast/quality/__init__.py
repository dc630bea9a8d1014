"""Event quality: measurement faults (:mod:`vmast.quality.faults`) and whether an event's
channels can make a drive file, with a suggested channel map (:mod:`vmast.quality.readiness`).

See ``docs/quality.md``.
"""

import vmast._numba_cache  # noqa: F401  (before the kernels: their persistent cache)
from vmast.quality.faults import (
    FAULT_KINDS,
    QA_MODES,
    QualityFlag,
    QualityReport,
    QualitySettings,
    Repair,
    check_channel,
    check_channels,
    check_key,
    repair_channels,
    report_from_flags,
)

__all__ = ["FAULT_KINDS", "QA_MODES", "QualityFlag", "QualityReport", "QualitySettings", "Repair",
           "check_channel", "check_channels", "check_key", "report_from_flags", "repair_channels"]

