"""Drive-file generation (thesis Chapter 4; ``docs/drivefile.md``).

:func:`make_drive_file` turns an event's accelerometer channels and a vehicle file into
the drive file — the global displacements of the frame-side mount points [mm] — plus a
JSON-able report and the arrays behind the thesis's plots (:class:`DriveFileResult`).
Presets: ``accurate`` (default) and ``thesis`` (:mod:`vmast.config.params`).
"""

import vmast._numba_cache  # noqa: F401  (before the kernels: their persistent cache)
from vmast.drivefile.pipeline import G0, DriveFileResult, drive_with_locations, make_drive_file

__all__ = ["make_drive_file", "DriveFileResult", "G0", "drive_with_locations"]
