"""The exception hierarchy of VMAST.

Every error a user can cause derives from :class:`VmastError`; input problems also
derive from :class:`ValueError` so that generic callers can catch them. Messages
name the file, channel or parameter and the offending value.
"""

from __future__ import annotations


class VmastError(Exception):
    """Base class of all VMAST errors."""


class InputError(VmastError, ValueError):
    """Bad input data: a corrupt or truncated file, a missing channel, NaN samples, ..."""


class FileFormatError(InputError):
    """A file that is not a valid DAC / RPC III / MAT / CSV / NPZ time history."""


class ConfigError(InputError):
    """An invalid vehicle, powertrain or processing-parameters file or value."""


class ModelError(VmastError, RuntimeError):
    """A computation that cannot proceed: a diverging simulation, a singular system, ..."""
