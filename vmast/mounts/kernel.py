"""The dynamic mount elements as the shaking kernel calls them, per mount axis.

``dyn = (dp, dpo, dcnt, dso, dx0, dv0, ctl)`` (built by :func:`pack_dynamic`):

* ``dp`` flat parameters (:mod:`vmast.mounts.elements`), ``dpo`` (nm, 3) their offsets,
  ``dcnt`` (nm, 3, 3) the numbers of Maxwell, slip and hydro elements per axis, ``dso`` (nm, 3)
  the index of the axis's first internal state in the integrated state vector (−1: a static
  axis);
* ``dx0``, ``dv0`` (nm, 3): each dynamic axis's deflection [m] and rate [m/s] at the start of
  the current step (work arrays);
* ``ctl`` (3,): the stage offset into the step [s], the length of the step just completed [s]
  (0 at the start of a run or chunk) and the mode (0: static — the dynamic elements are left
  out, as for the static equilibrium and the linearisation; 1: dynamic).

An integrator sets ``ctl`` before each right-hand-side evaluation. A stage at offset 0 is the
start of a step: the history states (Maxwell, slip) are first advanced over the completed step
(:func:`vmast.mounts.elements.axis_commit`) from the recorded start to the current deflection,
then the start is recorded; every stage's force comes from the states at the start of the step
(:func:`vmast.mounts.elements.axis_force_rates`), and the fluid states' rates go into ``dy``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import overload

from vmast.mounts.elements import _FM, axis_commit, axis_force_rates, n_states

__all__ = ["dynamic_axis_force", "dyn_force", "dyn_stage", "pack_dynamic", "DynamicPack"]

STATIC = 0.0
DYNAMIC = 1.0


# a call, not inlined: the RK4 loop inlines the right-hand side four times, and inlining the
# elements into every copy would multiply the compile time; only dynamic axes make the call
@njit(cache=True, fastmath=_FM, error_model="numpy")
def dynamic_axis_force(dyn, i, a, d, dv, y, dy):
    """Force [N] of the dynamic elements of mount i, axis a at deflection d [m], rate dv [m/s]
    (0 for a static axis or in static mode); see the module docstring."""
    dp, dpo, dcnt, dso, dx0, dv0, ctl = dyn
    so = dso[i, a]
    if so < 0 or ctl[2] == STATIC:
        return 0.0
    nmx = dcnt[i, a, 0]
    nsl = dcnt[i, a, 1]
    nhy = dcnt[i, a, 2]
    po = dpo[i, a]
    t = ctl[0]
    if t == 0.0:
        if ctl[1] > 0.0:
            axis_commit(dp, po, nmx, nsl, nhy, y, so, dx0[i, a], dv0[i, a], d, dv, ctl[1])
        dx0[i, a] = d
        dv0[i, a] = dv
    return axis_force_rates(dp, po, nmx, nsl, nhy, y, so, dx0[i, a], dv0[i, a], d, dv, t, dy)


def dyn_force(dyn, i, a, d, dv, y, dy):
    """Force [N] of the dynamic elements of mount i, axis a, for the shaking kernels: 0 when
    ``dyn`` is None (a model without dynamic mounts, or the static mode), otherwise
    :func:`dynamic_axis_force` for a dynamic axis. Compiled code only (see the overload)."""
    raise TypeError("dyn_force is called from compiled kernels only")


def dyn_stage(dyn, t, h_done):
    """Set the stage offset ``t`` [s] and the completed step ``h_done`` [s] in ``dyn``'s
    control array before a right-hand-side evaluation (nothing when ``dyn`` is None).
    Compiled code only."""
    raise TypeError("dyn_stage is called from compiled kernels only")


# Dispatch on the type of ``dyn``: a model without dynamic mounts (and every static-mode call:
# equilibrium, linearisation, modes) passes None, so its kernels hold no trace of the dynamic
# elements: no call in the right-hand side, whose array arguments numba's reference-count
# pruning then clears (a call left in it costs ~80 atomic reference-count operations per
# evaluation, several times the arithmetic of a three-mount powertrain).
@overload(dyn_force, inline="always")
def _ov_dyn_force(dyn, i, a, d, dv, y, dy):
    if isinstance(dyn, types.NoneType):
        def impl(dyn, i, a, d, dv, y, dy):
            return 0.0
    else:
        def impl(dyn, i, a, d, dv, y, dy):
            if dyn[3][i, a] < 0:
                return 0.0
            return dynamic_axis_force(dyn, i, a, d, dv, y, dy)
    return impl


@overload(dyn_stage, inline="always")
def _ov_dyn_stage(dyn, t, h_done):
    if isinstance(dyn, types.NoneType):
        def impl(dyn, t, h_done):
            return None
    else:
        def impl(dyn, t, h_done):
            ctl = dyn[6]
            ctl[0] = t
            ctl[1] = h_done
    return impl


class DynamicPack:
    """The packed dynamic elements of a powertrain (see :func:`pack_dynamic`)."""

    def __init__(self, dp, dpo, dcnt, dso, n_states, hydro_states, axes):
        self.dp = dp
        self.dpo = dpo
        self.dcnt = dcnt
        self.dso = dso
        self.n_states = n_states          # internal states in the state vector
        self.hydro_states = hydro_states  # [(mount index, axis index, state index of y)]
        self.axes = axes                  # {mount: {axis: MountAxisModel}}

    @property
    def active(self) -> bool:
        return self.n_states > 0

    def kernel_tuple(self, *, dynamic: bool) -> tuple | None:
        """``dyn`` for the kernels, with fresh work arrays; None when there is nothing dynamic
        to evaluate (no dynamic axis, or the static mode), which the kernels compile
        without any dynamic code (:func:`dyn_force`)."""
        if not dynamic or not self.active:
            return None
        nm = self.dso.shape[0]
        ctl = np.array([0.0, 0.0, DYNAMIC])
        return (self.dp, self.dpo, self.dcnt, self.dso, np.zeros((nm, 3)), np.zeros((nm, 3)),
                ctl)

    def relaxed_states(self, deflection_m: np.ndarray) -> np.ndarray:
        """Internal states of the relaxed mount (Maxwell forces 0, sliders unloaded, fluid at
        rest at the given mount-frame deflections (nm, 3) [m])."""
        s = np.zeros(self.n_states)
        for i, a, q in self.hydro_states:
            s[q - 13] = deflection_m[i, a]
        return s


def pack_dynamic(powertrain, mounts: tuple[str, ...]) -> DynamicPack:
    """Pack the ``dynamic`` / ``hydro`` tables of the powertrain's mounts (in the order
    ``mounts``) for the kernels; internal states are numbered from 13 on."""
    from vmast.mounts.model import AXES, axis_model

    nm = len(mounts)
    if powertrain is None:
        mounts = ()
    dpo = np.zeros((nm, 3), dtype=np.int64)
    dcnt = np.zeros((nm, 3, 3), dtype=np.int64)
    dso = -np.ones((nm, 3), dtype=np.int64)
    params: list[float] = []
    nxt = 13
    hydro = []
    axes: dict = {}
    for i, m in enumerate(mounts):
        b = powertrain.mounts[m]  # type: ignore[union-attr]
        for a, ax in enumerate(AXES):
            if ax not in b.dynamic and ax not in b.hydro:
                continue
            model = axis_model(b, ax)
            if not model.is_dynamic:
                continue
            axes.setdefault(m, {})[ax] = model
            nmx, nsl, nhy = model.counts()
            dcnt[i, a] = (nmx, nsl, nhy)
            dpo[i, a] = len(params)
            params.extend(model.packed().tolist())
            dso[i, a] = nxt
            if nhy:
                hydro.append((i, a, nxt + nmx + nsl))
            nxt += n_states(nmx, nsl, nhy)
    dp = np.array(params if params else [0.0], float)
    return DynamicPack(dp, dpo, dcnt, dso, nxt - 13, hydro, axes)
