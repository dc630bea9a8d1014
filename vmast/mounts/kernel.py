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
from numba import njit

from vmast.mounts.elements import _FM, axis_commit, axis_force_rates, n_states

__all__ = ["dynamic_axis_force", "pack_dynamic", "DynamicPack"]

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

    def kernel_tuple(self, *, dynamic: bool) -> tuple:
        """``dyn`` for the kernels, with fresh work arrays."""
        nm = self.dso.shape[0]
        ctl = np.array([0.0, 0.0, DYNAMIC if dynamic else STATIC])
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
