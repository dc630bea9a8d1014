"""VMAST — virtual multi-axis shaker table.

The numerical core: time-history I/O (:mod:`vmast.io`), configuration files
(:mod:`vmast.config`), drive-file generation (:mod:`vmast.drivefile`), the dynamic
shaking model (:mod:`vmast.shaking`) and rainflow fatigue (:mod:`vmast.fatigue`).

The core imports numpy/scipy (and numba, pydantic) only: nothing of the web,
the database or the service settings. Conventions (frames, units, rotation
sequence, channel order) are in ``docs/conventions.md``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("vmast")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
