"""Dynamic mount models: per-axis force elements (Maxwell, slip, hydro), their complex stiffness,
the virtual bushing rig and the fitting of bushing-test data (``docs/mounts.md``)."""

import vmast._numba_cache  # noqa: F401  (before the kernels: their persistent cache)
from vmast.mounts.model import (
    AXES,
    MountAxisModel,
    axis_model,
    describe_dynamic,
    dynamic_axes,
    mount_axis,
)
from vmast.mounts.rig import RigPoint, bushing_rig, sine_test

__all__ = ["AXES", "MountAxisModel", "axis_model", "describe_dynamic", "dynamic_axes",
           "mount_axis", "RigPoint", "bushing_rig", "sine_test"]
