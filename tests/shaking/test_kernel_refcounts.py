"""The shaking right-hand side must stay free of reference-count operations.

Numba increments and decrements the reference count of every array a function holds; its
pruning pass removes those pairs only when nothing in between can touch them. An inlined helper
taking arrays, or a call left in the right-hand side (such as the dynamic mount elements for a
model that has none), keeps ~80 atomic operations per evaluation, which made the PF 2.4 shake
14 times slower (issue 16's regression). This test compiles the right-hand side afresh (no
cache: numba cannot show the code of a cached function) and counts them in its own body.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from numba import njit

from vmast.config import load_powertrain
from vmast.shaking import _kernels as kern
from vmast.shaking.model import build_model

EX = Path(__file__).resolve().parents[2] / "examples" / "pf24"


def _own_body(ir: str, name: str) -> str:
    for fn in re.split(r"\ndefine ", ir)[1:]:
        m = re.search(r"@([^\s(]+)\(", fn.split("\n", 1)[0])
        sym = m.group(1) if m else ""
        if f"{name}B" in sym and not sym.startswith(("_ZN7cpython", "cfunc")):
            return fn
    raise AssertionError(f"no body of {name} in the module")


def _refops(model) -> tuple[int, int]:
    fresh = njit(fastmath=kern._FM, error_model="numpy")(kern.rhs.py_func)
    dy, wk = model.work_arrays()
    npts = model.n_mounts + model.n_links
    y = np.zeros(model.n_states)
    y[3] = 1.0
    args = model.kernel_args(dynamic=True)
    fresh(y, np.zeros((npts + 1, 3)), np.zeros((npts + 1, 3)), 0.0, args, dy, wk)
    (ir,) = fresh.inspect_llvm().values()
    body = _own_body(ir, "3rhs")
    return body.count("@NRT_incref("), body.count("@NRT_decref(")


def test_static_models_rhs_has_no_reference_counting():
    for f in ("powertrain.toml", "powertrain-nonlinear.toml", "powertrain-torque-rod.toml"):
        model = build_model(load_powertrain(EX / f))
        assert not model.dyn.active
        assert model.kernel_args(dynamic=True)[-1] is None     # compiled without dynamic code
        assert _refops(model) == (0, 0), f


def test_per_sample_outputs_have_no_reference_counting():
    """The time loops store every sample through ``_outputs``: with the call of the
    right-hand side in it, a tuple unpacked there or early returns (the former ``_record``)
    numba kept ~70 atomic count updates per sample, four fifths of its cost; it must stay at
    none. The check is sensitive: the former shape (the right-hand side called first, in the
    same function) has them."""
    model = build_model(load_powertrain(EX / "powertrain-torque-rod.toml"))
    nm, nl = model.n_mounts, model.n_links
    dy, wk = model.work_arrays()
    y = np.zeros(model.n_states)
    y[3] = 1.0
    out = np.zeros((kern.n_outputs(nm, nl), 4))
    states = np.zeros((4, model.n_states))
    fresh = njit(fastmath=kern._FM, error_model="numpy")(kern._outputs.py_func)
    fresh(1, y, model.r, model.rpm, model.rotated, out, states, dy, *wk[:6], 0.1, 1.0)
    (ir,) = fresh.inspect_llvm().values()
    body = _own_body(ir, "8_outputs")
    assert (body.count("@NRT_incref("), body.count("@NRT_decref(")) == (0, 0)
    assert np.all(np.isfinite(out[:, 1])) and np.array_equal(states[1], y)

    inner = njit(fastmath=kern._FM, error_model="numpy", inline="always")(kern._outputs.py_func)
    # the right-hand side called, as the former _record called it (kern.rhs is inlined by
    # LLVM now, which lets the pruning see through it)
    rhs = njit(fastmath=kern._FM, error_model="numpy")(kern.rhs.py_func)

    def former(k, y, xf, vf, mh, mp, out, states, dy, wk, max_defl, max_pitch):
        rhs(y, xf, vf, mh, mp, dy, wk)
        F, D, T, FG, LO, R = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5]
        return inner(k, y, mp[0], mp[1], mp[2], out, states, dy, F, D, T, FG, LO, R, max_defl,
                     max_pitch)
    bad = njit(fastmath=kern._FM, error_model="numpy")(former)
    npts = nm + nl
    bad(1, y, np.zeros((npts + 1, 3)), np.zeros((npts + 1, 3)), 0.0,
        model.kernel_args(dynamic=True), out, states, dy, wk, 0.1, 1.0)
    (ir,) = bad.inspect_llvm().values()
    assert _own_body(ir, "6former").count("@NRT_incref(") > 0
