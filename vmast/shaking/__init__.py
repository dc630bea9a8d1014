"""Dynamic shaking: one rigid powertrain on its bushings, driven by a drive file.

``shake(drive, powertrain, *, method="accurate", init="static", torque=None, progress=None)
-> ShakeResult`` and ``modes(powertrain) -> ModalResult``. Model, integrators, frames and
output channels: ``docs/shaking.md``.
"""

import vmast._numba_cache  # noqa: F401  (before the kernels: their persistent cache)
from vmast.shaking.model import ShakingModel, build_model, linearise, static_equilibrium
from vmast.shaking.simulate import ShakeResult, half_shaft_torque, shake, simulate

__all__ = ["shake", "ShakeResult", "simulate", "half_shaft_torque", "ShakingModel", "build_model", "linearise",
           "static_equilibrium"]

from vmast.shaking.modal import ModalResult, modes  # noqa: E402

__all__ += ["modes", "ModalResult"]
