"""Fast modal analysis for design studies: the same static equilibrium and central-difference
linearisation as :func:`vmast.shaking.modes`, without its per-evaluation Python overhead.

:func:`vmast.shaking.modes` linearises about the static equilibrium by calling the compiled
right-hand side through :func:`vmast.shaking.model._generalised_force` about a hundred times,
each call stacking the frame-side arrays into fresh ones; and it also differentiates the
frame-side input matrices, which the modes do not use. Here the same Newton iteration (same
start, step, damping and tolerance) and the same central differences (step 1e-7) call the same
kernel (:func:`vmast.shaking._kernels.rhs`) with the state built by the same quaternion
arithmetic (:mod:`vmast.shaking._quat`) and preallocated arrays (≈ 2 ms a design). The
equilibrium is the same; the result differs from :func:`vmast.shaking.modes` only by
floating-point rounding (frequencies to ~1e-12 relative at most;
``tests/studies/test_fastmodes.py``); a powertrain using features this path does not know
falls back to :func:`vmast.shaking.modes` itself.
"""

from __future__ import annotations

import numpy as np

from vmast.config.powertrain import PowertrainConfig
from vmast.errors import ModelError
from vmast.shaking import _aot as aot
from vmast.shaking import _quat
from vmast.shaking.modal import ModalResult, modes
from vmast.shaking.model import Equilibrium, LinearModel, ShakingModel, build_model

__all__ = ["fast_modes", "fast_linearise", "study_modes"]

_H = 1e-7  # central-difference step [m, rad], as vmast.shaking.model


class _Evaluator:
    """``[R_eqᵀ m v̇, I ω̇]`` at perturbed states, with every array allocated once."""

    def __init__(self, model: ShakingModel, torque: float = 0.0):
        from vmast.shaking.model import extend_frame

        self.model = model
        self.args = model.kernel_args()
        # driven points at rest (mount frame sides, then the links' chassis ends) + the
        # frame side's rotation row, as static_equilibrium / linearise build them
        self.xf = extend_frame(model, model.points0)
        self.vf = np.zeros_like(self.xf)
        self.mh = float(torque)
        self.dy, self.wk = model.work_arrays()
        self.y = np.zeros(model.n_states)
        self.mass = model.mass
        self.inertia = model.inertia

    def force(self, x: np.ndarray, q, Req: np.ndarray, du: np.ndarray | None, qr,
              dv: np.ndarray | None, dw: np.ndarray | None) -> np.ndarray:
        """Generalised force at CM ``x + Req du``, rotation ``q ⊗ qr``, velocities dv, dw
        (None: zero)."""
        y = self.y
        y[0:3] = x if du is None else x + Req @ du
        qq = q if qr is None else _quat.compose(q, qr)
        y[3] = qq[3]                    # (x, y, z, w) → the state's w, x, y, z
        y[4:7] = qq[:3]
        if dv is None:
            y[7:13] = 0.0
        else:
            y[7:10] = Req @ dv
            y[10:13] = dw
        aot.rhs(y, self.xf, self.vf, self.mh, self.args, self.dy, self.wk)
        out = np.empty(6)
        out[:3] = Req.T @ (self.mass * self.dy[7:10])
        out[3:] = self.inertia @ self.dy[10:13]
        return out


def _perturbations() -> list[tuple[np.ndarray, tuple]]:
    out = []
    for j in range(6):
        for sgn in (1.0, -1.0):
            du = np.zeros(3)
            th = np.zeros(3)
            (du if j < 3 else th)[j % 3] = sgn * _H
            out.append((du if j < 3 else None, _quat.from_rotvec(th) if j >= 3 else None))
    return out


_PERT = _perturbations()


def _equilibrium(ev: _Evaluator, *, tol: float = 1e-10, max_iter: int = 60) -> Equilibrium:
    model = ev.model
    x = model.cm0.copy()
    q = _quat.IDENTITY
    for it in range(1, max_iter + 1):
        Req = _quat.as_matrix(q)
        q0 = ev.force(x, q, Req, None, None, None, None)
        J = np.empty((6, 6))
        for j in range(6):
            dp, qp = _PERT[2 * j]
            dm, qm = _PERT[2 * j + 1]
            J[:, j] = (ev.force(x, q, Req, dp, qp, None, None)
                       - ev.force(x, q, Req, dm, qm, None, None)) / (2 * _H)
        try:
            step = np.linalg.solve(J, -q0)
        except np.linalg.LinAlgError:
            raise ModelError(
                f"powertrain{' ' + repr(model.name) if model.name else ''}: no static "
                "equilibrium: the mount system's stiffness matrix is singular (a rigid-body "
                "direction without stiffness)") from None
        if not np.all(np.isfinite(step)):
            raise ModelError("powertrain: static equilibrium: Newton step is not finite")
        big = np.max(np.abs(step))
        if big > 0.02:
            step *= 0.02 / big
        x = x + Req @ step[:3]
        q = _quat.compose(q, _quat.from_rotvec(step[3:]))
        if np.max(np.abs(step)) < tol:
            Req = _quat.as_matrix(q)
            res = float(np.max(np.abs(ev.force(x, q, Req, None, None, None, None))))
            return Equilibrium(x=x, rotvec=_quat.as_rotvec(q), residual=res, iterations=it)
    raise ModelError(
        f"powertrain: static equilibrium did not converge in {max_iter} Newton iterations "
        f"(last step {np.max(np.abs(step)):.3g}); check the stiffness curves")


def fast_linearise(model: ShakingModel) -> LinearModel:
    """M, K, C about the static equilibrium (no torque, fixed frame side); the frame-side input
    matrices ``BK``, ``BC`` are left empty (shape (6, 0)): the modes do not use them."""
    ev = _Evaluator(model)
    eq = _equilibrium(ev)
    q = _quat.from_rotvec(eq.rotvec)
    Req = _quat.as_matrix(q)
    K = np.empty((6, 6))
    C = np.empty((6, 6))
    for j in range(6):
        dp, qp = _PERT[2 * j]
        dm, qm = _PERT[2 * j + 1]
        K[:, j] = -(ev.force(eq.x, q, Req, dp, qp, None, None)
                    - ev.force(eq.x, q, Req, dm, qm, None, None)) / (2 * _H)
        e = np.zeros(6)
        e[j] = _H
        C[:, j] = -(ev.force(eq.x, q, Req, None, None, e[:3], e[3:])
                    - ev.force(eq.x, q, Req, None, None, -e[:3], -e[3:])) / (2 * _H)
    M = np.zeros((6, 6))
    M[:3, :3] = model.mass * np.eye(3)
    M[3:, 3:] = model.inertia
    empty = np.zeros((6, 0))
    return LinearModel(M=M, K=K, C=C, BK=empty, BC=empty, equilibrium=eq)


#: the powertrain / bushing keys this path was written for; a file setting any other key
#: (a later model extension) is handed to :func:`vmast.shaking.modes` itself
_KNOWN_TOP = {"name", "mass_kg", "cm_mm", "inertia_kg_mm2", "mounts", "gravity_m_per_s2",
              "half_shaft", "rotational_reference", "links"}
_KNOWN_MOUNT = {"location_mm", "stiffness_n_per_mm", "damping_n_s_per_mm",
                "rotational_stiffness_n_mm_per_deg", "rotational_damping_n_mm_s_per_deg",
                "curve", "axes_deg", "stiffness_matrix_n_per_mm", "damping_matrix_n_s_per_mm"}


def _supported(powertrain: PowertrainConfig) -> bool:
    """Whether this path models everything the powertrain file uses (else: modes() itself)."""
    if set(powertrain.model_fields_set) - _KNOWN_TOP:
        return False
    return all(not (set(b.model_fields_set) - _KNOWN_MOUNT) for b in powertrain.mounts.values())


def fast_modes(powertrain: PowertrainConfig) -> ModalResult:
    """:func:`vmast.shaking.modes` of the powertrain, about 30 times faster (same equations)."""
    if not _supported(powertrain):
        return modes(powertrain)
    model = build_model(powertrain)
    return modes(powertrain, linear=fast_linearise(model))


def study_modes(powertrain: PowertrainConfig):
    """The modes a study evaluates: with dynamic mounts (frequency-dependent stiffness,
    ``docs/mounts.md``) those of :func:`vmast.mounts.modal.dynamic_modes` (storage stiffness
    at each mode's frequency, iterated); otherwise :func:`fast_modes`."""
    from vmast.mounts.model import dynamic_axes

    if dynamic_axes(powertrain):
        from vmast.mounts.modal import dynamic_modes

        return dynamic_modes(powertrain)
    return fast_modes(powertrain)
