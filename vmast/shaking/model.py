"""The rigid powertrain on bushings as arrays (SI), its static equilibrium and its
linearisation.

:func:`build_model` converts a :class:`~vmast.config.PowertrainConfig` (mm, N/mm, kg·mm², deg)
into a :class:`ShakingModel` (m, N/m, kg·m², rad). :func:`static_equilibrium` solves for the
rest position under gravity (Newton iteration). :func:`linearise` gives the 6×6 mass, stiffness
and damping matrices about a rest position, in the coordinates ``q = (u, θ)``: ``u`` the
centre-of-mass displacement along the axes of P at that position [m], ``θ`` a small rotation
about them [rad] (``x = x_eq + R_eq u``, ``R = R_eq exp([θ]×)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator

from vmast.config.mounts import mount_rotation
from vmast.config.powertrain import PowertrainConfig
from vmast.errors import ModelError
from vmast.shaking import _aot as aot
from vmast.shaking import _kernels as kern
from vmast.shaking import _quat

__all__ = ["ShakingModel", "build_model", "static_equilibrium", "Equilibrium", "linearise",
           "LinearModel", "state_from_pose", "AXES"]

AXES = ("x", "y", "z")
MM = 1e-3
DEG = math.pi / 180.0


@dataclass(frozen=True, eq=False)
class ShakingModel:
    """Arrays of the rigid-body model, all SI (see :mod:`vmast.shaking._kernels`).

    Attributes
    ----------
    mounts : tuple of str
        Mount names, in the order of the arrays' first axis.
    r : (nm, 3) array [m]
        Powertrain-side bushing points from the centre of mass, in P.
    frame0 : (nm, 3) array [m]
        Initial positions of the frame-side points in G (the bushing locations).
    cm0 : (3,) array [m]
        Initial position of the centre of mass in G.
    rpm : (nm, 3, 3) array
        Mount frames ``R_PM`` (columns: the mount's x, y, z axes in P).
    rotated : (nm,) bool array
        False where ``R_PM`` is the identity (the kernel skips the products).
    klin, cdmp : (nm, 3) arrays [N/m], [N·s/m]
        Per mount axis (mount frame): the diagonal of the rate matrices.
    kcpl, ccpl : (nm, 3, 3) arrays [N/m], [N·s/m]
        Off-diagonal rates of coupled mounts (mount frame; zero diagonal).
    coupled : (nm,) bool array
        True where a mount has off-diagonal rates.
    plin : (nm,) bool array
        True for an inclined mount whose force is linear: the kernel then uses ``kp``/``cp``.
    kp, cp : (nm, 3, 3) arrays [N/m], [N·s/m]
        ``R_PM K_M R_PMᵀ`` and ``R_PM C_M R_PMᵀ``: the rates of the ``plin`` mounts in P.
    krot, crot : (nm, 3) arrays [N·m/rad], [N·m·s/rad]
        About the mount axes.
    ctab : (nm, 3) int array
        −1 for a linear axis, else the index of its force–deflection table.
    tab_off, tab_x, tab_c : table storage (breakpoints [m], PCHIP coefficients [N/m^k]).
    mass : float [kg]
    inertia, inv_inertia : (3, 3) arrays [kg·m²], [1/(kg·m²)]
    gravity : float [m/s²]
    links : tuple of str
        Link names, in the order of the link arrays.
    link_points : tuple of str
        The links' chassis points (their drive channels ``<point>_x, _y, _z``).
    lr : (nl, 3) array [m]
        Powertrain ends of the links from the centre of mass, in P.
    link0 : (nl, 3) array [m]
        Initial positions of the links' chassis ends in G.
    lk, lc, l0 : (nl,) arrays [N/m], [N·s/m], [m]
        Axial stiffness, damping and rest length of the links.
    """

    mounts: tuple[str, ...]
    r: np.ndarray
    frame0: np.ndarray
    cm0: np.ndarray
    klin: np.ndarray
    cdmp: np.ndarray
    krot: np.ndarray
    crot: np.ndarray
    ctab: np.ndarray
    tab_off: np.ndarray
    tab_x: np.ndarray
    tab_c: np.ndarray
    mass: float
    inertia: np.ndarray
    inv_inertia: np.ndarray
    gravity: float
    rpm: np.ndarray = None
    rotated: np.ndarray = None
    kcpl: np.ndarray = None
    ccpl: np.ndarray = None
    coupled: np.ndarray = None
    plin: np.ndarray = None
    kp: np.ndarray = None
    cp: np.ndarray = None
    links: tuple[str, ...] = ()
    link_points: tuple[str, ...] = ()
    lr: np.ndarray = None
    link0: np.ndarray = None
    lk: np.ndarray = None
    lc: np.ndarray = None
    l0: np.ndarray = None
    name: str = ""
    nonlinear: bool = False
    meta: dict = field(default_factory=dict)
    #: dynamic mount elements (:func:`vmast.mounts.kernel.pack_dynamic`); None: none
    dyn: object = None

    def __post_init__(self):
        nm = len(self.mounts)
        defaults = {"rpm": np.repeat(np.eye(3)[None], nm, axis=0),
                    "rotated": np.zeros(nm, dtype=np.bool_),
                    "kcpl": np.zeros((nm, 3, 3)), "ccpl": np.zeros((nm, 3, 3)),
                    "coupled": np.zeros(nm, dtype=np.bool_),
                    "plin": np.zeros(nm, dtype=np.bool_),
                    "kp": np.zeros((nm, 3, 3)), "cp": np.zeros((nm, 3, 3)),
                    "lr": np.zeros((0, 3)), "link0": np.zeros((0, 3)), "lk": np.zeros(0),
                    "lc": np.zeros(0), "l0": np.zeros(0)}
        if self.dyn is None:
            from vmast.mounts.kernel import pack_dynamic

            defaults["dyn"] = pack_dynamic(None, self.mounts)
        for k, v in defaults.items():
            if getattr(self, k) is None:
                object.__setattr__(self, k, v)

    @property
    def n_mounts(self) -> int:
        return len(self.mounts)

    @property
    def n_links(self) -> int:
        return len(self.links)

    @property
    def points0(self) -> np.ndarray:
        """Initial driven points in G (nm + nl, 3) [m]: mount frame sides, link chassis ends."""
        return np.ascontiguousarray(np.vstack([self.frame0, self.link0]))

    @property
    def has_rotational(self) -> bool:
        return bool(np.any(self.krot) or np.any(self.crot))

    @property
    def n_states(self) -> int:
        """Length of the integrated state vector: 13 rigid-body states plus the dynamic mounts'
        internal states (:mod:`vmast.mounts.kernel`)."""
        return 13 + self.dyn.n_states

    def kernel_args(self, *, dynamic: bool = False) -> tuple:
        """The model arrays as the one tuple ``mp`` the kernels take (after the drive
        arguments; one argument, since a Python call with more than 30 arguments cannot be
        inlined by numba)."""
        return (self.r, self.rpm, self.rotated, self.klin, self.cdmp, self.kcpl, self.ccpl,
                self.coupled, self.plin, self.kp, self.cp, self.krot, self.crot, self.has_rotational, self.ctab,
                self.tab_off, self.tab_x, self.tab_c, self.lr, self.lk, self.lc, self.l0,
                self.mass, self.inertia, self.inv_inertia, self.gravity,
                self.dyn.kernel_tuple(dynamic=dynamic))

    def work_arrays(self) -> tuple:
        """Fresh kernel outputs ``dy`` (13,) and ``wk = (F, D, T, FG, LO, R)`` (see
        :func:`vmast.shaking._kernels.rhs`)."""
        return np.empty(self.n_states), kern.work_arrays(self.n_mounts, self.n_links)


def build_model(powertrain: PowertrainConfig, *, gravity: float | None = None) -> ShakingModel:
    """Convert the powertrain file's boundary units to SI arrays.

    Parameters
    ----------
    powertrain : PowertrainConfig
    gravity : float, optional
        Override of the file's ``gravity_m_per_s2`` [m/s²].
    """
    names = tuple(powertrain.mounts)
    nm = len(names)
    cm = np.asarray(powertrain.cm_mm, float) * MM
    loc = np.array([powertrain.mounts[m].location_mm for m in names], float) * MM
    kmat = np.zeros((nm, 3, 3))
    cmat = np.zeros((nm, 3, 3))
    rpm = np.empty((nm, 3, 3))
    rotated = np.zeros(nm, dtype=np.bool_)
    for i, m in enumerate(names):
        b = powertrain.mounts[m]
        kmat[i] = (np.asarray(b.stiffness_matrix_n_per_mm, float)
                   if b.stiffness_matrix_n_per_mm is not None
                   else np.diag(np.asarray(b.stiffness_n_per_mm, float))) * 1e3
        cmat[i] = (np.asarray(b.damping_matrix_n_s_per_mm, float)
                   if b.damping_matrix_n_s_per_mm is not None
                   else np.diag(np.asarray(b.damping_n_s_per_mm, float))) * 1e3
        rpm[i] = mount_rotation(b.axes_deg)
        rotated[i] = not np.array_equal(rpm[i], np.eye(3))
    klin = np.array(np.diagonal(kmat, axis1=1, axis2=2), order="C")
    cdmp = np.array(np.diagonal(cmat, axis1=1, axis2=2), order="C")
    kcpl = kmat.copy()
    ccpl = cmat.copy()
    for a in range(3):
        kcpl[:, a, a] = 0.0
        ccpl[:, a, a] = 0.0
    coupled = np.any(kcpl != 0.0, axis=(1, 2)) | np.any(ccpl != 0.0, axis=(1, 2))
    # N·mm/deg -> N·m/rad
    krot = np.array([powertrain.mounts[m].rotational_stiffness_n_mm_per_deg for m in names],
                    float) * MM / DEG
    crot = np.array([powertrain.mounts[m].rotational_damping_n_mm_s_per_deg for m in names],
                    float) * MM / DEG
    ctab = -np.ones((nm, 3), dtype=np.int64)
    offs = [0]
    xs: list[np.ndarray] = []
    cs: list[np.ndarray] = []
    for i, m in enumerate(names):
        for a, ax in enumerate(AXES):
            curve = powertrain.mounts[m].curve.get(ax)
            if curve is None:
                continue
            d = np.asarray(curve.deflection_mm, float) * MM
            f = np.asarray(curve.force_n, float)
            pp = PchipInterpolator(d, f, extrapolate=True)
            ctab[i, a] = len(xs)
            xs.append(d)
            cs.append(np.ascontiguousarray(pp.c.T))  # (n-1, 4), highest power first
            offs.append(offs[-1] + d.size)
            klin[i, a] = float(pp.derivative()(0.0))  # only informative
    # inclined linear mounts: rates transformed to P once (the kernel's cheap path)
    from vmast.mounts.kernel import pack_dynamic

    dyn = pack_dynamic(powertrain, names)
    plin = rotated & np.all(ctab < 0, axis=1) & np.all(dyn.dso < 0, axis=1)
    kp = np.einsum("nij,njk,nlk->nil", rpm, kmat, rpm)
    cp = np.einsum("nij,njk,nlk->nil", rpm, cmat, rpm)
    kp[~plin] = 0.0
    cp[~plin] = 0.0
    tab_x = np.concatenate(xs) if xs else np.zeros(1)
    tab_c = np.concatenate(cs, axis=0) if cs else np.zeros((1, 4))
    inertia = powertrain.inertia_kg_mm2.tensor_kg_mm2() * MM * MM
    g = powertrain.gravity_m_per_s2 if gravity is None else float(gravity)
    lnames = tuple(powertrain.links)
    links = [powertrain.links[k] for k in lnames]
    lp = np.array([lk.powertrain_mm for lk in links], float).reshape(-1, 3) * MM
    lch = np.array([lk.chassis_mm for lk in links], float).reshape(-1, 3) * MM
    return ShakingModel(
        mounts=names, r=np.ascontiguousarray(loc - cm), frame0=loc, cm0=cm,
        klin=klin, cdmp=cdmp, krot=krot, crot=crot, ctab=ctab,
        tab_off=np.asarray(offs, dtype=np.int64), tab_x=tab_x, tab_c=tab_c,
        mass=float(powertrain.mass_kg), inertia=inertia, inv_inertia=np.linalg.inv(inertia),
        gravity=float(g), rpm=np.ascontiguousarray(rpm), rotated=rotated,
        kcpl=np.ascontiguousarray(kcpl), ccpl=np.ascontiguousarray(ccpl), coupled=coupled,
        plin=plin, kp=np.ascontiguousarray(kp), cp=np.ascontiguousarray(cp),
        links=lnames, link_points=tuple(lk.chassis_point for lk in links),
        lr=np.ascontiguousarray(lp - cm), link0=np.ascontiguousarray(lch),
        lk=np.array([lk.stiffness_n_per_mm for lk in links], float) * 1e3,
        lc=np.array([lk.damping_n_s_per_mm for lk in links], float) * 1e3,
        l0=np.array([lk.rest_length_mm() for lk in links], float) * MM,
        name=powertrain.name, nonlinear=bool(xs), dyn=dyn)


def state_from_pose(model: ShakingModel, x: np.ndarray, rotvec: np.ndarray,
                    v: np.ndarray | None = None, w: np.ndarray | None = None) -> np.ndarray:
    """The 13-element state from a CM position [m], rotation vector [rad] and velocities."""
    q = _quat.from_rotvec(rotvec)  # scalar last: scipy's from_rotvec, bit for bit
    y = np.zeros(13)
    y[0:3] = x
    y[3] = q[3]
    y[4:7] = q[0:3]
    if v is not None:
        y[7:10] = v
    if w is not None:
        y[10:13] = w
    return y


def extend_frame(model: ShakingModel, xf: np.ndarray, extra=None) -> np.ndarray:
    """Driven-point array (nm + nl, 3) → (nm + nl + 1, 3) with the frame side's rotation
    vector (or its rate) ``extra`` [rad, rad/s] as the last row (zero if not given); see the
    kernels."""
    xf = np.asarray(xf, float)
    npts = model.n_mounts + model.n_links
    if xf.shape[0] == npts + 1:
        return np.ascontiguousarray(xf)
    if xf.shape[0] != npts:
        raise ValueError(f"driven points must have {npts} rows (mounts, then links), got "
                         f"{xf.shape[0]}")
    row = np.zeros((1, 3)) if extra is None else np.asarray(extra, float).reshape(1, 3)
    return np.ascontiguousarray(np.vstack([xf, row]))


def _generalised_force(model: ShakingModel, y: np.ndarray, xf: np.ndarray, vf: np.ndarray,
                       mh: float, r_eq: np.ndarray, args: tuple | None = None,
                       work: tuple | None = None) -> np.ndarray:
    """``[R_eqᵀ m v̇, I ω̇]`` [N, N·m] at state y (the net force and moment on the body);
    ``args``/``work``: the model's kernel arguments and work arrays, when the caller keeps
    them over its evaluations (default: fresh ones)."""
    xf = extend_frame(model, xf)
    vf = extend_frame(model, vf)
    dy, wk = model.work_arrays() if work is None else work
    aot.rhs(y, xf, vf, float(mh), model.kernel_args() if args is None else args, dy, wk)
    out = np.empty(6)
    out[:3] = r_eq.T @ (model.mass * dy[7:10])
    out[3:] = model.inertia @ dy[10:13]
    return out


def _perturbed_state(model: ShakingModel, x_eq: np.ndarray, r_eq: tuple, q6: np.ndarray,
                     qd6: np.ndarray, Req: np.ndarray | None = None) -> np.ndarray:
    """The state at coordinates ``q6``, rates ``qd6`` about the pose ``(x_eq, r_eq)``
    (``r_eq`` a quaternion ``(x, y, z, w)``, :mod:`._quat`; ``Req``: its matrix, when the
    caller has it)."""
    if Req is None:
        Req = _quat.as_matrix(r_eq)
    qq = _quat.compose(r_eq, _quat.from_rotvec(q6[3:]))
    y = np.zeros(13)
    y[0:3] = x_eq + Req @ q6[:3]
    y[3] = qq[3]
    y[4:7] = qq[:3]
    y[7:10] = Req @ qd6[:3]
    y[10:13] = qd6[3:]
    return y


@dataclass(frozen=True)
class Equilibrium:
    """A rest position: CM position ``x`` [m] in G, rotation ``rotvec`` [rad], the residual
    [N, N·m] and the number of Newton iterations."""

    x: np.ndarray
    rotvec: np.ndarray
    residual: float
    iterations: int


def static_equilibrium(model: ShakingModel, *, frame: np.ndarray | None = None,
                       torque: float = 0.0, chassis_rotation: np.ndarray | None = None,
                       tol: float = 1e-10, max_iter: int = 60) -> Equilibrium:
    """Rest position under gravity (Newton iteration on the six rigid-body coordinates).

    Parameters
    ----------
    model : ShakingModel
    frame : (nm + nl, 3) array [m], optional
        Driven point positions in G (mount frame sides, then link chassis ends; default:
        their initial positions).
    torque : float [N·m]
        Constant half-shaft torque about P's y axis.
    chassis_rotation : (3,) array [rad], optional
        Rotation vector of the frame side (rotational bushings' reference; default zero).
    tol : float
        Convergence on the coordinate update [m or rad].
    """
    xf = extend_frame(model, model.points0 if frame is None else frame, chassis_rotation)
    vf = np.zeros_like(xf)
    x = model.cm0.copy()
    # the pose's rotation as a quaternion tuple: scipy's Rotation arithmetic bit for bit
    # (vmast.shaking._quat), without a Rotation object per evaluation
    rot = _quat.IDENTITY
    zero6 = np.zeros(6)
    scale = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    # the kernel's arguments and work arrays once for the ~40 evaluations
    args = model.kernel_args()
    work = model.work_arrays()
    for it in range(1, max_iter + 1):
        r_mat = _quat.as_matrix(rot)

        def Q(q6, x=x, rot=rot, Req=r_mat):
            return _generalised_force(model, _perturbed_state(model, x, rot, q6, zero6, Req),
                                      xf, vf, torque, Req, args, work)
        q0 = Q(zero6)
        J = np.empty((6, 6))
        for j in range(6):
            e = np.zeros(6)
            e[j] = 1e-7 * scale[j]
            J[:, j] = (Q(e) - Q(-e)) / (2 * e[j])
        try:
            step = np.linalg.solve(J, -q0)
        except np.linalg.LinAlgError:
            raise ModelError(
                f"powertrain{' ' + repr(model.name) if model.name else ''}: no static equilibrium: the mount system's "
                "stiffness matrix is singular (a rigid-body direction without stiffness)"
            ) from None
        if not np.all(np.isfinite(step)):
            raise ModelError("powertrain: static equilibrium: Newton step is not finite")
        # damp very large steps (strongly nonlinear curves)
        big = np.max(np.abs(step))
        if big > 0.02:
            step *= 0.02 / big
        x = x + _quat.as_matrix(rot) @ step[:3]
        rot = _quat.compose(rot, _quat.from_rotvec(step[3:]))
        if np.max(np.abs(step)) < tol:
            res = float(np.max(np.abs(Q(zero6, x, rot, _quat.as_matrix(rot)))))
            return Equilibrium(x=x, rotvec=_quat.as_rotvec(rot), residual=res, iterations=it)
    raise ModelError(
        f"powertrain: static equilibrium did not converge in {max_iter} Newton iterations "
        f"(last step {np.max(np.abs(step)):.3g}); check the stiffness curves")


@dataclass(frozen=True)
class LinearModel:
    """Linearisation about a rest position, in the coordinates ``q = (u, θ)`` of this module.

    ``M q̈ + C q̇ + K q = B_K x_f + B_C ẋ_f`` with ``x_f`` the driven points' displacements
    (3 (nm + nl), global, point-major order x, y, z: mounts, then link chassis ends) [m].
    """

    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    BK: np.ndarray
    BC: np.ndarray
    equilibrium: Equilibrium

    def state_eigenvalues(self) -> np.ndarray:
        """Eigenvalues [1/s] of the first-order state matrix ``[[0, I], [−M⁻¹K, −M⁻¹C]]``."""
        Minv = np.linalg.inv(self.M)
        A = np.zeros((12, 12))
        A[:6, 6:] = np.eye(6)
        A[6:, :6] = -Minv @ self.K
        A[6:, 6:] = -Minv @ self.C
        return np.linalg.eigvals(A)


def linearise(model: ShakingModel, equilibrium: Equilibrium | None = None, *,
              frame: np.ndarray | None = None, torque: float = 0.0,
              chassis_rotation: np.ndarray | None = None) -> LinearModel:
    """Mass, stiffness, damping and input matrices about a rest position (central differences
    of the compiled right-hand side)."""
    eq = equilibrium or static_equilibrium(model, frame=frame, torque=torque,
                                           chassis_rotation=chassis_rotation)
    npts = model.n_mounts + model.n_links
    xf0 = np.asarray(model.points0 if frame is None else frame, float)[:npts]
    rot_row = np.zeros((1, 3)) if chassis_rotation is None else np.reshape(chassis_rotation,
                                                                           (1, 3))
    rot = _quat.from_rotvec(eq.rotvec)
    Req = _quat.as_matrix(rot)
    zero6 = np.zeros(6)
    vf0 = np.zeros_like(xf0)

    args = model.kernel_args()
    work = model.work_arrays()

    def Q(q6, qd6, dxf, dvf):
        return _generalised_force(model, _perturbed_state(model, eq.x, rot, q6, qd6, Req),
                                  np.vstack([xf0 + dxf.reshape(npts, 3), rot_row]),
                                  np.vstack([vf0 + dvf.reshape(npts, 3), np.zeros((1, 3))]),
                                  torque, Req, args, work)

    h = 1e-7
    z9 = np.zeros(3 * npts)
    K = np.empty((6, 6))
    C = np.empty((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        K[:, j] = -(Q(e, zero6, z9, z9) - Q(-e, zero6, z9, z9)) / (2 * h)
        C[:, j] = -(Q(zero6, e, z9, z9) - Q(zero6, -e, z9, z9)) / (2 * h)
    BK = np.empty((6, 3 * npts))
    BC = np.empty((6, 3 * npts))
    for j in range(3 * npts):
        e = np.zeros(3 * npts)
        e[j] = h
        BK[:, j] = (Q(zero6, zero6, e, z9) - Q(zero6, zero6, -e, z9)) / (2 * h)
        BC[:, j] = (Q(zero6, zero6, z9, e) - Q(zero6, zero6, z9, -e)) / (2 * h)
    M = np.zeros((6, 6))
    M[:3, :3] = model.mass * np.eye(3)
    M[3:, 3:] = model.inertia
    return LinearModel(M=M, K=K, C=C, BK=BK, BC=BC, equilibrium=eq)
