"""Artificial events with exact ground truth (thesis 4.3.1), for validation and demos.

* :func:`make_event` — a known chassis motion (reference-point translations and ZYX Euler
  angles as band-limited sums of sinusoids, exact derivatives), optional flexibility at each
  accelerometer, exact accelerometer readings in g (centripetal and Coriolis terms
  included, optional DC-coupled gravity), noise, bias, a tone and drift; returns a
  :class:`SyntheticEvent` with the ground-truth drive file, Euler angles, flexibility, ω, α.
* :func:`write_event` — an event folder of DAC files plus ``vehicle.toml`` and ``truth/``.
* :func:`accuracy` — the one definition of "error against truth" used by the tests, the
  ``vmast demo`` command and the service.

Conventions: ``docs/conventions.md``; model and file layout: ``docs/synthetic.md``.
"""

from vmast.synthetic.accuracy import accuracy, band_rms_error, distance_change
from vmast.synthetic.event import (
    DEFAULT_VEHICLE,
    SyntheticEvent,
    default_vehicle,
    make_event,
    write_event,
)
from vmast.synthetic.kinematics import (
    GRAVITY,
    body_angular_acceleration,
    body_rates,
    rotation_matrix,
)
from vmast.synthetic.motion import ChassisMotion, MotionState
from vmast.synthetic.signals import SineSum

__all__ = [
    "make_event", "write_event", "SyntheticEvent", "accuracy", "band_rms_error",
    "distance_change", "default_vehicle", "DEFAULT_VEHICLE", "ChassisMotion", "MotionState",
    "SineSum", "rotation_matrix", "body_rates", "body_angular_acceleration", "GRAVITY",
]
