"""Event quality: measurement faults (:mod:`vmast.quality.faults`) and whether an event's
channels can make a drive file, with a suggested channel map (:mod:`vmast.quality.readiness`).

See ``docs/quality.md``.
"""

import functools
import hashlib
import json
import math
from pathlib import Path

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
    repair_channels,
)

__all__ = ["FAULT_KINDS", "QA_MODES", "QualityFlag", "QualityReport", "QualitySettings", "Repair",
           "check_channel", "check_channels", "check_key", "report_from_flags", "repair_channels"]


@functools.cache
def check_key() -> str:
    """What :func:`check_channels` with the default settings computes, as a key: a digest of
    the detectors' source and of the default settings. Flags stored with this key beside the
    samples they were found on (the service does at upload) can stand in for a new check of
    those very samples (:func:`report_from_flags`); any change of the detectors or their
    defaults changes the key, and such flags are found again."""
    import vmast
    from vmast.quality import faults

    try:
        h = hashlib.sha256(Path(faults.__file__).read_bytes())
    except OSError:       # no source beside the bytecode: the package version stands in
        h = hashlib.sha256(vmast.__version__.encode())
    h.update(json.dumps(QualitySettings().to_dict(), sort_keys=True).encode())
    return h.hexdigest()[:32]


def report_from_flags(channels, flags) -> QualityReport:
    """The :class:`QualityReport` that :func:`check_channels` (default settings) gives for
    ``channels``, from the flags it found on them before (``flags``: channel name → the
    flags' ``to_dict()``, e.g. stored at upload under :func:`check_key`)."""
    chans = list(channels.channels if hasattr(channels, "channels") else channels)
    out = []
    for ch in chans:
        for d in flags[ch.name]:
            d = dict(d)
            if d.get("size") is None:      # to_dict() writes non-finite sizes as None
                d["size"] = math.nan
            out.append(QualityFlag(**d))
    out.sort(key=lambda f: (f.start_s, f.channel, f.kind))
    return QualityReport(flags=tuple(out), channels=tuple(c.name for c in chans),
                         duration_s=max(c.duration for c in chans), settings=QualitySettings())
