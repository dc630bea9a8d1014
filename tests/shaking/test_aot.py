"""The shaking kernels compiled ahead of time (vmast.shaking._aot, `vmast aot`).

A module is built here from the sources as they are (numba's pycc, the host's C compiler) into
a temporary directory: its kernels must give the JIT's results bit for bit, for every method
and for the models whose argument types it was compiled for; calls of other types (dynamic
mounts, another layout, an int where a float goes) must take the JIT; a module of another
stamp, a damaged one or ``VMAST_AOT=0`` must leave the JIT in charge; and a fresh process on
an empty kernel cache must compile none of the shaking kernels for its first shakes.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vmast.config import load_powertrain
from vmast.shaking import _aot, shake
from vmast.shaking.model import build_model

ROOT = Path(__file__).resolve().parents[2]
PF24 = ROOT / "examples" / "pf24"


@pytest.fixture(scope="module")
def aot_dir(tmp_path_factory):
    if not (shutil.which("cc") or shutil.which("gcc")):
        pytest.skip("no C compiler on this machine: the kernels can only be compiled at run "
                    "time here (vmast aot says so)")
    d = tmp_path_factory.mktemp("aot")
    # this process's dispatchers first compile a dynamic mount's variants (as a test session's
    # have, by the time it gets here): the module must hold the reference runs' types only
    from vmast.drivefile import make_drive_file
    from vmast.synthetic import make_event
    ev = make_event(duration_s=2.0, fs_hz=512.0, seed=5, ramp_s=0.25)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("VMAST_AOT", "0")
        _aot._reset()
        shake(make_drive_file(ev.event, ev.vehicle, preset="accurate").drive,
              load_powertrain(PF24 / "powertrain-hydro.toml"))
    path = _aot.build(d)
    assert path.is_file() and path.parent == d
    old = _aot.DIRECTORY
    _aot.DIRECTORY = d
    _aot._reset()
    yield d
    _aot.DIRECTORY = old
    _aot._reset()


@pytest.fixture()
def drive():
    # 40 s: the loops run in two chunks, their output arguments slices of the arrays
    from vmast.config import load_vehicle
    from vmast.drivefile import make_drive_file
    from vmast.synthetic import make_event
    ev = make_event(duration_s=40.0, fs_hz=512.0, seed=3,
                    vehicle=load_vehicle(PF24 / "vehicle.toml"))
    return make_drive_file(ev.event, ev.vehicle, preset="accurate").drive


def _calls() -> dict[str, int]:
    return {k.name: k.aot_calls for k in _aot._KERNELS}


def _shake_both(monkeypatch, drive, pt, method):
    monkeypatch.setenv("VMAST_AOT", "0")
    _aot._reset()
    jit = shake(drive, pt, method=method)
    assert not _aot.loaded()
    monkeypatch.setenv("VMAST_AOT", "1")
    _aot._reset()
    before = _calls()
    ahead = shake(drive, pt, method=method)
    assert _aot.loaded()
    after = _calls()
    return jit, ahead, {k: after[k] - before[k] for k in after}


LOOP = {"accurate": "run_etd4", "heun": "run_heun", "rk4": "run_rk4"}


@pytest.mark.parametrize("fname", ["powertrain.toml", "powertrain-nonlinear.toml",
                                   "powertrain-stiff-front.toml"])
@pytest.mark.parametrize("method", ["accurate", "heun", "rk4"])
def test_ahead_of_time_kernels_give_the_jit_results_bit_for_bit(aot_dir, monkeypatch, drive,
                                                               fname, method) -> None:
    pt = load_powertrain(PF24 / fname)
    jit, ahead, used = _shake_both(monkeypatch, drive, pt, method)
    # the ahead-of-time code ran: the time loop (every chunk), the Python-side right-hand
    # sides (static equilibrium, linearisation, preload) and the drive's spline
    assert used[LOOP[method]] >= 2, used
    assert used["rhs"] > 10, used
    if method != "heun":
        assert used["spline_rows"] >= 1, used
    for name in jit.loads.names:
        assert np.array_equal(jit.loads[name].data, ahead.loads[name].data), name
    for name in jit.motion.names:
        assert np.array_equal(jit.motion[name].data, ahead.motion[name].data), name
    assert np.array_equal(jit.states, ahead.states)
    assert jit.summary["channels"] == ahead.summary["channels"]


def test_torque_rod_and_links_run_ahead_of_time(aot_dir, monkeypatch, drive) -> None:
    from vmast.config import load_vehicle
    pt = load_powertrain(PF24 / "powertrain-torque-rod.toml")
    veh = load_vehicle(PF24 / "vehicle-torque-rod.toml")
    from vmast.drivefile import drive_with_locations, make_drive_file
    from vmast.synthetic import make_event
    ev = make_event(duration_s=20.0, fs_hz=512.0, seed=1)
    d = drive_with_locations(make_drive_file(ev.event, veh, preset="accurate"))
    jit, ahead, used = _shake_both(monkeypatch, d, pt, "accurate")
    assert used["run_etd4"] >= 1 and used["rhs"] > 10, used
    for name in jit.loads.names:
        assert np.array_equal(jit.loads[name].data, ahead.loads[name].data), name


def test_dynamic_mounts_take_the_jit(aot_dir, monkeypatch, drive) -> None:
    """The hydromount's internal states make other argument types: no ahead-of-time
    variant fits, the JIT runs them (and gives what it gave before)."""
    pt = load_powertrain(PF24 / "powertrain-hydro.toml")
    jit, ahead, used = _shake_both(monkeypatch, drive, pt, "accurate")
    assert used["run_rk4"] == 0 and used["run_etd4"] == 0, used
    for name in jit.loads.names:
        assert np.array_equal(jit.loads[name].data, ahead.loads[name].data), name


def test_arguments_of_other_types_take_the_jit(aot_dir) -> None:
    pt = load_powertrain(PF24 / "powertrain.toml")
    m = build_model(pt)
    args = m.kernel_args()
    xf = np.zeros((m.n_mounts + m.n_links + 1, 3))
    xf[:-1] = m.points0
    vf = np.zeros_like(xf)
    y = np.zeros(13)
    y[:3] = m.cm0
    y[3] = 1.0
    y[7:] = [0.1, -0.2, 0.3, 0.5, -0.4, 0.2]
    want, wk0 = m.work_arrays()
    _aot.rhs.jit()(y, xf, vf, 3.0, args, want, wk0)
    assert _aot.loaded()
    cases = {
        "same types": (y, xf, vf, 3.0),
        "a strided state": (np.repeat(y, 2)[::2], xf, vf, 3.0),
        "a Fortran-ordered frame": (y, np.asfortranarray(xf), vf, 3.0),
        "an int torque": (y, xf, vf, 3),
    }
    for label, (yy, xx, vv, mh) in cases.items():
        got, wk = m.work_arrays()
        n0 = _aot.rhs.aot_calls
        _aot.rhs(yy, xx, vv, mh, args, got, wk)
        assert np.array_equal(got, want), label
        assert (_aot.rhs.aot_calls - n0) == (1 if label == "same types" else 0), label


def test_module_of_another_stamp_or_disabled_is_not_used(aot_dir, monkeypatch) -> None:
    monkeypatch.setattr(_aot, "stamp", lambda: "0" * 20)
    _aot._reset()
    assert not _aot.loaded()
    monkeypatch.undo()
    monkeypatch.setenv("VMAST_AOT", "off")
    _aot._reset()
    assert not _aot.loaded()
    monkeypatch.delenv("VMAST_AOT")
    _aot._reset()
    assert _aot.loaded()


def test_a_damaged_module_is_skipped_with_a_message(aot_dir, tmp_path, monkeypatch,
                                                    capsys, drive) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    _aot.module_path(bad).write_bytes(b"\x7fELF not really a shared object")
    shutil.copy(aot_dir / f"{_aot.module_name()}.json", bad)
    monkeypatch.setattr(_aot, "DIRECTORY", bad)
    _aot._reset()
    r = shake(drive, load_powertrain(PF24 / "powertrain.toml"), method="heun")
    assert "ahead-of-time kernels are not used" in capsys.readouterr().err
    assert not _aot.loaded()
    assert np.isfinite(r.loads[r.loads.names[0]].data).all()


def test_cli_knows_an_up_to_date_module(aot_dir) -> None:
    r = subprocess.run([sys.executable, "-m", "vmast.cli", "aot", "--if-missing", "--dir",
                        str(aot_dir)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "up to date" in r.stdout and str(aot_dir) in r.stdout
    meta = json.loads((aot_dir / f"{_aot.module_name()}.json").read_text())
    assert {e["entry"] for e in meta["exports"]} == set(_aot.ENTRIES)


COLD = r"""
import json, sys
from pathlib import Path
from numba.core import event
compiled = []
class L(event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__name__)
    def on_end(self, ev):
        pass
event.register("numba:compile", L())
from vmast.shaking import _aot
_aot.DIRECTORY = Path(sys.argv[1])
import numpy as np
from vmast.config import load_powertrain
from vmast.io import ChannelSet
from vmast.shaking import shake
t = np.arange(512) / 512.0
data = np.column_stack([0.3 * np.sin(2 * np.pi * (3 + k) * t) for k in range(9)])
d = ChannelSet.from_array(data, [f"{m}_{a}" for m in "ABC" for a in "xyz"], "mm", 1 / 512.0)
pt = load_powertrain(sys.argv[2])
shake(d, pt)
shake(d, pt, method="heun")
print(json.dumps({"compiled": compiled, "loaded": _aot.loaded()}))
"""


def test_a_fresh_process_on_an_empty_cache_compiles_no_shaking_kernel(aot_dir,
                                                                       tmp_path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "VMAST_AOT"}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "empty-cache")
    r = subprocess.run([sys.executable, "-c", COLD, str(aot_dir),
                        str(PF24 / "powertrain.toml")], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["loaded"]
    assert not set(res["compiled"]) & {"rhs", "run_etd4", "run_heun", "run_rk4",
                                       "spline_rows", "_outputs"}, res["compiled"]


def test_vmast_shake_says_it_compiles_only_when_it_does(aot_dir, tmp_path) -> None:
    """On an empty kernel cache `vmast shake` says "compiling the solver" for a model whose
    kernels are not compiled ahead of time (dynamic mount states), not for one whose are."""
    from vmast.io import ChannelSet, write_timeseries
    t = np.arange(1024) / 512.0
    data = np.column_stack([0.2 * np.sin(2 * np.pi * (3 + k) * t) for k in range(9)])
    drive = ChannelSet.from_array(data, [f"{m}_{a}" for m in "ABC" for a in "xyz"], "mm",
                                  1 / 512.0, name="d")
    write_timeseries(tmp_path / "d.csv", drive)
    env = {k: v for k, v in os.environ.items() if k != "VMAST_AOT"}
    env.update(NUMBA_CACHE_DIR=str(tmp_path / "empty-cache"), VMAST_AOT_DIR=str(aot_dir))
    said = {}
    for fname in ("powertrain.toml", "powertrain-hydro.toml"):
        r = subprocess.run([sys.executable, "-m", "vmast.cli", "shake", str(tmp_path / "d.csv"),
                            "--powertrain", str(PF24 / fname), "--method", "heun", "--out",
                            str(tmp_path / fname)], cwd=ROOT, env=env, capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        said[fname] = "compiling the solver" in r.stderr
    assert said == {"powertrain.toml": False, "powertrain-hydro.toml": True}


def test_without_a_c_compiler_vmast_aot_says_so_and_leaves_nothing(tmp_path) -> None:
    """`vmast aot` where the C toolchain fails (CC pointing at a compiler that always fails):
    exit status 1, a message naming the consequence, no module left behind."""
    env = dict(os.environ, CC="/bin/false", LDSHARED="/bin/false")
    r = subprocess.run([sys.executable, "-m", "vmast.cli", "aot", "--dir", str(tmp_path)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "could not compile the kernels ahead of time" in r.stderr
    assert "compiled at their first use instead" in r.stderr
    assert not list(tmp_path.glob("_aot_*")), list(tmp_path.iterdir())
