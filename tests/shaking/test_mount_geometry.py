"""Mount frames (``axes_deg``), coupled rate matrices and torque-rod links: today's results
unchanged, the outputs' frames, Newton–Euler at every sample, bad input."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from mount_cases import case, case_dict, chassis_drive, points
from scipy.spatial.transform import Rotation
from shaking_helpers import EX, PF24, random_drive

from vmast.config import dump_toml, load_powertrain
from vmast.config.mounts import mount_rotation
from vmast.errors import ConfigError, InputError
from vmast.io import ChannelSet
from vmast.shaking import modes, shake

DATA = Path(__file__).parent / "data"
G = 9.80665


# ---------------------------------------------------------------- today's results, exactly
def _golden_drive(arr):
    names = [f"{m}_{a}" for m in "ABC" for a in "xyz"]
    return ChannelSet.from_array(arr, names, "mm", 1 / 512.0, name="golden")


def _explicit_defaults(pt_dict):
    """The same file with axes_deg = [0, 0, 0] and diagonal matrices written out."""
    d = copy.deepcopy(pt_dict)
    for b in d["mounts"].values():
        b["axes_deg"] = [0.0, 0.0, 0.0]
        if not b.get("curve"):
            k = b.pop("stiffness_n_per_mm")
            b["stiffness_matrix_n_per_mm"] = np.diag(k).tolist()
            c = b.pop("damping_n_s_per_mm", [0.0, 0.0, 0.0])
            b["damping_matrix_n_s_per_mm"] = np.diag(c).tolist()
    return d


#: main before mount frames, coupled rates and links existed: "today's model" of issue 10
PRE_FRAMES = "38c5b70"
_CASES = [(f, m) for f in ("powertrain", "powertrain-nonlinear") for m in ("accurate", "heun")]
#: the golden `accurate` outputs were recorded with the automatic step of the time (|λ|h ≤ 0.07
#: until issue 16: 16 and 21 RK4 steps per sample)
_SUBSTEPS = {"powertrain": 16, "powertrain-nonlinear": 21}
#: the method of today that is the pre-frames one
_NOW = {"accurate": "rk4", "heun": "heun"}

_RECORD = """
import sys, tomllib
from pathlib import Path
import numpy as np
from vmast.config import load_powertrain
from vmast.io import ChannelSet
from vmast.shaking import shake
drive, ex, out = np.load(sys.argv[1]), Path(sys.argv[2]), {}
names = [f"{m}_{a}" for m in "ABC" for a in "xyz"]
drv = ChannelSet.from_array(drive["drive"], names, "mm", 1 / 512.0, name="golden")
for f, method, sub in [%s]:
    r = shake(drv, load_powertrain(ex / f"{f}.toml"), method=method, substeps=sub)
    for cs in (r.loads, r.motion):
        for ch in cs.channels:
            out[f"{f}|{method}|{ch.name}"] = ch.data
    out[f"{f}|{method}|states"] = r.states
np.savez(sys.argv[3], **out)
"""


def _outputs(res) -> dict[str, np.ndarray]:
    return {**{c.name: c.data for c in res.loads.channels},
            **{c.name: c.data for c in res.motion.channels}, "states": res.states}


@pytest.fixture(scope="module")
def pre_frames_outputs(tmp_path_factory):
    """The outputs and states of the pre-frames model, computed now, on this machine.

    Bit-for-bit comparisons of compiled floating point only hold within one build: numba
    compiles for the host CPU, and LLVM's choice of fused multiply-adds and vector code
    differs between CPU models (the stored golden below was recorded on another host; its
    curve-table outputs differ from 38c5b70's own outputs here by 3e-14). So the reference is
    the pre-frames code itself (``git archive``), run in a subprocess with its own kernel
    cache in this environment."""
    import subprocess
    import sys
    root = Path(__file__).resolve().parents[2]
    ok = subprocess.run(["git", "-C", str(root), "cat-file", "-e", f"{PRE_FRAMES}^{{commit}}"],
                        capture_output=True)
    if ok.returncode != 0:
        pytest.skip(f"the pre-frames model (commit {PRE_FRAMES}) is not in this checkout's git "
                    "history (a shallow clone or a source archive); the stored golden test "
                    "still runs")
    tmp = tmp_path_factory.mktemp("pre_frames")
    src = tmp / "src"
    src.mkdir()
    arch = subprocess.run(["git", "-C", str(root), "archive", PRE_FRAMES, "vmast"],
                          capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=arch, check=True)
    script = tmp / "record.py"
    script.write_text(_RECORD % ", ".join(
        f"({f!r}, {m!r}, {_SUBSTEPS[f] if m == 'accurate' else None})" for f, m in _CASES))
    out = tmp / "pre.npz"
    env = {**__import__("os").environ, "PYTHONPATH": str(src),
           "NUMBA_CACHE_DIR": str(tmp / "numba")}
    subprocess.run([sys.executable, str(script), str(DATA / "golden_diagonal.npz"), str(EX),
                    str(out)], env=env, check=True, cwd=tmp, timeout=600)
    return np.load(out)


@pytest.mark.parametrize("file", ["powertrain", "powertrain-nonlinear"])
@pytest.mark.parametrize("method", ["accurate", "heun"])
@pytest.mark.parametrize("explicit", [False, True])
def test_axis_aligned_diagonal_mounts_give_todays_outputs_bit_for_bit(
        file, method, explicit, pre_frames_outputs):
    """Axis-aligned diagonal mounts, by default or written out (``axes_deg = [0, 0, 0]``,
    diagonal matrices), give exactly the pre-frames model's outputs and states: every channel
    and every sample, linear mounts and curve tables, both integrators."""
    gold = np.load(DATA / "golden_diagonal.npz")
    import tomllib
    d = tomllib.loads((EX / f"{file}.toml").read_text())
    pt = load_powertrain(_explicit_defaults(d) if explicit else d)
    sub = _SUBSTEPS[file] if method == "accurate" else None
    # the pre-frames `accurate` was RK4 (today's method "rk4"; `accurate` is ETDRK4 since
    # issue 16, held to its convergence and reference tests instead)
    got = _outputs(shake(_golden_drive(gold["drive"]), pt, method=_NOW[method], substeps=sub))
    keys = [k for k in pre_frames_outputs.files if k.startswith(f"{file}|{method}|")]
    assert sorted(k.split("|")[2] for k in keys) == sorted(got)   # no new channels either
    for k in keys:
        np.testing.assert_array_equal(got[k.split("|")[2]], pre_frames_outputs[k], err_msg=k)
    if explicit and method == "accurate":
        # today's `accurate` (ETDRK4): the written-out frame gives the default's outputs exactly
        drv = _golden_drive(gold["drive"])
        a = _outputs(shake(drv, pt))
        b = _outputs(shake(drv, load_powertrain(d)))
        assert sorted(a) == sorted(b)
        for name in a:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.mark.parametrize("file", ["powertrain", "powertrain-nonlinear"])
@pytest.mark.parametrize("method", ["accurate", "heun"])
def test_axis_aligned_diagonal_mounts_match_the_stored_golden(file, method):
    """``data/golden_diagonal.npz`` (``data/make_golden.py``) holds the pre-frames model's
    outputs as recorded on the host where it was written, for checkouts without git history.
    Linear mounts reproduce it bit for bit on every host seen so far; curve tables (spline
    polynomials, more room for the compiler's fused multiply-adds) to 1e-12 of the channel's
    peak, the host-to-host spread (3e-14 measured between two AMD EPYC hosts)."""
    gold = np.load(DATA / "golden_diagonal.npz")
    pt = load_powertrain(EX / f"{file}.toml")
    sub = _SUBSTEPS[file] if method == "accurate" else None
    got = _outputs(shake(_golden_drive(gold["drive"]), pt, method=_NOW[method], substeps=sub))
    keys = [k for k in gold.files if k.startswith(f"{file}|{method}|")]
    assert sorted(k.split("|")[2] for k in keys) == sorted(set(got) - {"states"})
    for k in keys:
        g = gold[k]
        if file == "powertrain":
            np.testing.assert_array_equal(got[k.split("|")[2]], g, err_msg=k)
        else:
            np.testing.assert_allclose(got[k.split("|")[2]], g, rtol=0,
                                       atol=1e-12 * float(np.max(np.abs(g))), err_msg=k)
    if method == "accurate":
        # today's `accurate` (ETDRK4, automatic step) stays within 1e-4 of the AC RMS of the
        # recorded outputs
        auto = shake(_golden_drive(gold["drive"]), pt)
        assert auto.summary["settings"]["substeps_per_sample"] < sub
        now = _outputs(auto)
        for k in keys:
            g = gold[k]
            ac = np.sqrt(np.mean((g - g.mean()) ** 2))
            if ac > 0:
                assert np.max(np.abs(now[k.split("|")[2]] - g)) <= 1e-4 * ac, k


# ---------------------------------------------------------------- frames of the outputs
def test_mount_rotation_convention():
    R = mount_rotation([30.0, 0.0, 0.0])       # yaw about z: x axis turns towards +y
    np.testing.assert_allclose(R[:, 0], [np.cos(np.pi / 6), 0.5, 0.0], atol=1e-15)
    R = mount_rotation([10.0, 20.0, 30.0])
    np.testing.assert_allclose(R, Rotation.from_euler("ZYX", [10, 20, 30], degrees=True)
                               .as_matrix(), atol=1e-15)
    assert np.array_equal(mount_rotation([0.0, 0.0, 0.0]), np.eye(3))


def test_inclined_isotropic_mount_equals_the_axis_aligned_one():
    """An isotropic bushing has no preferred axes: inclining it changes nothing in P, and its
    mount-frame outputs are the P-frame ones rotated into the mount frame."""
    iso = copy.deepcopy(PF24)
    tilted = copy.deepcopy(PF24)
    tilted["mounts"]["A"]["axes_deg"] = [25.0, -35.0, 40.0]
    drv = random_drive(1.0, rms_mm=1.0, seed=4)
    a = shake(drv, load_powertrain(iso))
    b = shake(drv, load_powertrain(tilted))
    R = mount_rotation([25.0, -35.0, 40.0])
    Fp = np.column_stack([a.loads[f"F_A_{x}"].data for x in "xyz"])
    Fg = np.column_stack([b.loads[f"Fg_A_{x}"].data for x in "xyz"])
    Fm = np.column_stack([b.loads[f"F_A_{x}"].data for x in "xyz"])
    Dm = np.column_stack([b.loads[f"defl_A_{x}"].data for x in "xyz"])
    Dp = np.column_stack([a.loads[f"defl_A_{x}"].data for x in "xyz"])
    scale = np.abs(Fp).max()
    assert np.max(np.abs(Fg - Fp)) < 1e-9 * scale
    assert np.max(np.abs(Fm - Fp @ R)) < 1e-9 * scale          # F_M = R_PMᵀ F_P
    assert np.max(np.abs(Dm - Dp @ R)) < 1e-9 * np.abs(Dp).max()
    for k in "xyz":       # the other mounts and the motion are unaffected
        np.testing.assert_allclose(b.loads[f"F_C_{k}"].data, a.loads[f"F_C_{k}"].data,
                                   rtol=0, atol=1e-9 * scale)
    assert "Fg_A_x" not in a.loads and "Fg_B_x" in b.loads   # only with inclined mounts


def test_inclined_stiff_axis_carries_the_load_along_it():
    """A mount stiff along its own z, inclined by 30° about y: the static force is along
    the mount's z and the P-frame force is its rotation."""
    d = case_dict("a")
    pt = load_powertrain(d)
    res = shake(chassis_drive(points(d), seconds=0.5, rot_deg=0.0, trans_mm=0.0,
                              flex_mm=0.0), pt)
    st = res.summary["static_equilibrium"]
    for m in "ABC":
        R = mount_rotation(d["mounts"][m]["axes_deg"])
        np.testing.assert_allclose(R @ np.array(st["force_n"][m]),
                                   st["force_powertrain_frame_n"][m], atol=1e-8)
        k = np.array(d["mounts"][m]["stiffness_n_per_mm"])
        np.testing.assert_allclose(np.array(st["force_n"][m]),
                                   k * np.array(st["deflection_mm"][m]), rtol=1e-9, atol=1e-9)
    # the three P-frame forces carry the weight
    total = sum(np.array(st["force_powertrain_frame_n"][m]) for m in "ABC")
    Rb = Rotation.from_euler("ZYX", [st["yaw_deg"], st["pitch_deg"], st["roll_deg"]],
                             degrees=True).as_matrix()
    np.testing.assert_allclose(Rb @ total, [0.0, 0.0, pt.mass_kg * G], atol=1e-6)


def test_coupled_matrix_force_law():
    d = case_dict("b")
    pt = load_powertrain(d)
    res = shake(chassis_drive(points(d), seconds=1.0, seed=2), pt)
    K = np.array(d["mounts"]["B"]["stiffness_matrix_n_per_mm"])
    D = np.column_stack([res.loads[f"defl_B_{x}"].data for x in "xyz"])
    F = np.column_stack([res.loads[f"F_B_{x}"].data for x in "xyz"])
    # spring part: the static preload is F = K δ
    st = res.summary["static_equilibrium"]
    np.testing.assert_allclose(st["force_n"]["B"], K @ np.array(st["deflection_mm"]["B"]),
                               rtol=1e-9)
    # damping part: the residual F − Kδ correlates with the deflection rate through C
    C = np.array(d["mounts"]["B"]["damping_matrix_n_s_per_mm"])
    rate = np.gradient(D, res.loads["F_B_x"].dt, axis=0)
    resid = F - D @ K.T
    pred = rate @ C.T
    err = np.sqrt(np.mean((resid - pred)[5:-5] ** 2)) / np.sqrt(np.mean(pred[5:-5] ** 2))
    assert err < 0.05, err


def test_link_outputs_follow_the_rod_geometry():
    d = case_dict("c")
    pt = load_powertrain(d)
    drv = chassis_drive(points(d), seconds=1.0, seed=3)
    res = shake(drv, pt)
    L = res.loads
    assert {"F_R", "L_R"} <= set(L.names) and "F_C_x" not in L.names
    assert L["F_R"].units == "N" and L["L_R"].units == "mm"
    # geometry: chassis end (drive) minus the powertrain end carried by the body
    eul = np.column_stack([res.motion[k].data for k in ("yaw", "pitch", "roll")])
    R = Rotation.from_euler("ZYX", eul, degrees=True).as_matrix()
    x = res.states[:, :3] * 1e3
    cm = np.array(pt.cm_mm)
    pe = x + np.einsum("nij,j->ni", R, np.array(d["links"]["R"]["powertrain_mm"]) - cm)
    ce = np.array(d["links"]["R"]["chassis_mm"]) + np.column_stack(
        [drv[f"R_{a}"].data for a in "xyz"])
    length = np.linalg.norm(ce - pe, axis=1)
    L0 = np.linalg.norm(np.subtract(d["links"]["R"]["chassis_mm"],
                                    d["links"]["R"]["powertrain_mm"]))
    np.testing.assert_allclose(L["L_R"].data, length - L0, atol=1e-8)
    ldot = np.gradient(length, drv.dt)
    force = 800.0 * (length - L0) + 2.0 * ldot
    err = np.sqrt(np.mean((L["F_R"].data - force)[5:-5] ** 2)) / np.sqrt(np.mean(force ** 2))
    assert err < 5e-3, err
    st = res.summary["static_equilibrium"]
    assert st["link_length_change_mm"]["R"] == pytest.approx(L["L_R"].data[0], abs=1e-12)
    assert st["link_force_n"]["R"] == pytest.approx(800.0 * L["L_R"].data[0], rel=1e-9)


def test_free_length_sets_the_rods_rest_length():
    """Mounts A and B alone leave the rotation about the line A–B free, so the rod's static
    force is set by the weight's moment about that line whatever its free length, and a rod
    made 1 mm short turns the powertrain until the rod is about 1 mm shorter."""
    out = {}
    for short in (0.0, 1.0):
        d = case_dict("c")
        L0 = np.linalg.norm(np.subtract(d["links"]["R"]["chassis_mm"],
                                        d["links"]["R"]["powertrain_mm"]))
        if short:
            d["links"]["R"]["free_length_mm"] = L0 - short
        res = shake(chassis_drive(points(d), seconds=0.3, rot_deg=0.0, trans_mm=0.0,
                                  flex_mm=0.0), load_powertrain(d))
        st = res.summary["static_equilibrium"]
        out[short] = (st["link_force_n"]["R"], L0 - short + st["link_length_change_mm"]["R"])
    assert out[1.0][0] == pytest.approx(out[0.0][0], rel=0.02)
    assert out[0.0][1] - out[1.0][1] == pytest.approx(1.0, rel=0.01)


@pytest.mark.parametrize("which", ["a", "b", "c"])
def test_newton_and_euler_laws_at_every_sample(which):
    """m R a = R (ΣF_P + Σ F_link Rᵀn) + m g and I α = Σ r×F_P + Σ ρ×F_link,P − ω×Iω from
    the output channels (mount forces in P, link forces along the rod)."""
    d = case_dict(which)
    pt = load_powertrain(d)
    drv = chassis_drive(points(d), seconds=1.0, seed=5)
    res = shake(drv, pt)
    Lo, Mo = res.loads, res.motion
    eul = np.column_stack([Mo[k].data for k in ("yaw", "pitch", "roll")])
    R = Rotation.from_euler("ZYX", eul, degrees=True).as_matrix()
    cm = np.array(pt.cm_mm) * 1e-3
    inclined = any(np.any(b.axes_deg) for b in pt.mounts.values())
    F_all, r_all = [], []
    for m, b in pt.mounts.items():
        pre = "Fg" if inclined else "F"
        F_all.append(np.column_stack([Lo[f"{pre}_{m}_{a}"].data for a in "xyz"]))
        r_all.append(np.array(b.location_mm) * 1e-3 - cm)
    x = res.states[:, :3]
    for name, lk in pt.links.items():
        ce = (np.array(lk.chassis_mm) + np.column_stack(
            [drv[f"{lk.chassis_point}_{a}"].data for a in "xyz"])) * 1e-3
        rho = np.array(lk.powertrain_mm) * 1e-3 - cm
        n = ce - (x + np.einsum("nij,j->ni", R, rho))
        n /= np.linalg.norm(n, axis=1)[:, None]
        F_all.append(np.einsum("nji,nj->ni", R, n) * Lo[f"F_{name}"].data[:, None])
        r_all.append(rho)
    F = np.stack(F_all, 1)
    a_p = np.column_stack([Mo[f"cm_a_{a}"].data for a in "xyz"]) * 1e-3
    lhs = pt.mass_kg * np.einsum("nij,nj->ni", R, a_p)
    rhs = np.einsum("nij,nj->ni", R, F.sum(axis=1)) + np.array([0, 0, -pt.mass_kg * G])
    assert np.max(np.abs(lhs - rhs)) < 1e-9 * np.abs(rhs).max()
    mom = np.cross(np.array(r_all)[None], F).sum(axis=1)
    In = pt.inertia_kg_mm2.tensor_kg_mm2() * 1e-6
    w = res.states[:, 10:13]
    alpha = np.column_stack([Mo[f"cm_alpha_{a}"].data for a in "xyz"]) * np.pi / 180
    resid = alpha @ In.T - (mom - np.cross(w, w @ In.T))
    assert np.max(np.abs(resid)) < 1e-9 * np.abs(mom).max()


@pytest.mark.parametrize("which", ["a", "b", "c"])
def test_static_equilibrium_and_modes_with_geometry(which):
    pt = case(which)
    res = modes(pt)
    f = res.frequencies_hz
    assert np.all(np.isfinite(f)) and np.all(f > 1.0) and np.all(f < 60.0)
    assert res.to_dict()["modes"][0]["frequency_hz"] == f[0]


def test_heun_close_to_accurate_with_geometry():
    d = case_dict("c")
    pt = load_powertrain(d)
    drv = chassis_drive(points(d), seconds=2.0, seed=6)
    a = shake(drv, pt)
    h = shake(drv, pt, method="heun")
    for k in ("F_R", "F_A_z", "F_B_x"):
        x, y = a.loads[k].data, h.loads[k].data
        nrms = np.sqrt(np.mean((x - y) ** 2)) / np.std(x)
        assert nrms < 0.1, (k, nrms)    # as for the diagonal model (test_integrators)


@pytest.mark.parametrize("which", ["a", "b", "c"])
def test_geometry_round_trips_through_toml(which):
    pt = case(which)
    again = load_powertrain("x.toml", text=dump_toml(pt))
    assert again == pt


# ---------------------------------------------------------------- bad input
PT = (EX / "powertrain.toml").read_text()
KB = "stiffness_n_per_mm = [2000.0, 2000.0, 2000.0]"
LINK = """
[links.R]
chassis_point = "R"
chassis_mm = [420.0, -60.0, 10.0]
powertrain_mm = [250.0, -60.0, 30.0]
stiffness_n_per_mm = 800.0
"""


def _mount_a(extra: str, drop_k: bool = False) -> str:
    text = PT
    if drop_k:
        text = text.replace(KB + "\n", "", 1)
    return text.replace("[mounts.B]", extra + "\n[mounts.B]", 1)


@pytest.mark.parametrize(("text", "expect"), [
    (_mount_a("stiffness_matrix_n_per_mm = [[700.0, 50.0, 0.0], [40.0, 450.0, 0.0], "
              "[0.0, 0.0, 1600.0]]", drop_k=True),
     ["pt.toml", "mounts.A.stiffness_matrix_n_per_mm", "700.0", "symmetric", "[0][1] = 50",
      "[1][0] = 40"]),
    (_mount_a("stiffness_matrix_n_per_mm = [[700.0, 900.0, 0.0], [900.0, 450.0, 0.0], "
              "[0.0, 0.0, 1600.0]]", drop_k=True),
     ["mounts.A.stiffness_matrix_n_per_mm", "900.0", "positive definite", "eigenvalues"]),
    (_mount_a("damping_matrix_n_s_per_mm = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], "
              "[0.0, 0.0, 1.0]]").replace("damping_n_s_per_mm = [15.0, 15.0, 15.0]\n", "", 1),
     ["mounts.A.damping_matrix_n_s_per_mm", "2.0", "positive semi-definite"]),
    (_mount_a("axes_deg = [0.0, nan, 0.0]"), ["mounts.A.axes_deg", "nan", "finite"]),
    (_mount_a("axes_deg = [inf, 0.0, 0.0]"), ["mounts.A.axes_deg", "inf", "finite"]),
    (_mount_a("axes_deg = [0.0, 10.0]"), ["mounts.A.axes_deg", "10.0"]),
    (_mount_a("stiffness_matrix_n_per_mm = [[700.0, 0.0, 0.0], [0.0, 450.0, 0.0], "
              "[0.0, 0.0, 1600.0]]"),
     ["mounts.A", "either stiffness_n_per_mm", "not both", "2000.0"]),
    (_mount_a("stiffness_matrix_n_per_mm = [[700.0, 0.0, 0.0], [0.0, 450.0, 0.0], "
              "[0.0, 0.0, 1600.0]]\n[mounts.A.curve.z]\ndeflection_mm = [-1.0, 1.0]\n"
              "force_n = [-1000.0, 1000.0]", drop_k=True),
     ["mounts.A", "cannot be combined with curve", "z"]),
    (_mount_a("", drop_k=True), ["mounts.A", "stiffness_n_per_mm", "required"]),
    (_mount_a("stiffness_matrix_n_per_mm = [[700.0, 0.0, 0.0], [0.0, nan, 0.0], "
              "[0.0, 0.0, 1600.0]]", drop_k=True),
     ["mounts.A.stiffness_matrix_n_per_mm[1][1]", "nan", "finite"]),
    (PT + LINK.replace("chassis_mm = [420.0, -60.0, 10.0]", "chassis_mm = [250.0, -60.0, 30.0]"),
     ["pt.toml", "links.R", "zero length", "[250.0, -60.0, 30.0]"]),
    (PT + LINK.replace("stiffness_n_per_mm = 800.0", "stiffness_n_per_mm = -800.0"),
     ["links.R.stiffness_n_per_mm", "-800.0", "positive"]),
    (PT + LINK.replace("stiffness_n_per_mm = 800.0",
                       "stiffness_n_per_mm = 800.0\nfree_length_mm = 0.0"),
     ["links.R.free_length_mm", "0.0", "positive"]),
    (PT + LINK.replace("powertrain_mm = [250.0, -60.0, 30.0]", "powertrain_mm = [250.0, nan, 30.0]"),
     ["links.R.powertrain_mm", "nan", "finite"]),
    (PT + LINK.replace("[links.R]", "[links.A]"), ["links.A", "already a mount"]),
    (PT + LINK.replace('chassis_point = "R"', 'chassis_point = ""'),
     ["links.R.chassis_point", "non-empty"]),
])
def test_bad_geometry_input_is_one_line_naming_file_key_and_value(text, expect):
    with pytest.raises(ConfigError) as info:
        load_powertrain("pt.toml", text=text)
    msg = str(info.value)
    assert "\n" not in msg
    for part in expect:
        assert part in msg, msg


def test_link_without_drive_channels_is_refused_naming_them():
    pt = load_powertrain("pt.toml", text=PT + LINK)
    drv = random_drive(0.2)          # has A_x … C_z only
    with pytest.raises(InputError) as info:
        shake(drv, pt)
    msg = str(info.value)
    for part in ("link 'R'", "R_x", "R_y", "R_z", "[locations.R]"):
        assert part in msg, msg


def test_unused_drive_channels_are_ignored(pf24):
    base = random_drive(0.3, seed=9)
    extra = ChannelSet(list(base.channels) + list(
        ChannelSet.from_array(np.ones((base.n, 3)), ["R_x", "R_y", "R_z"], "mm", base.dt)
        .channels), name=base.name)
    a = shake(base, pf24)
    b = shake(extra, pf24)
    np.testing.assert_array_equal(a.loads["F_A_z"].data, b.loads["F_A_z"].data)
