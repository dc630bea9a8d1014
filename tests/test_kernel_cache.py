"""The compiled kernels' persistent cache (vmast._numba_cache) and the warm-up (vmast.warmup).

Real processes, real numba compiles: a kernel compiled by one install is loaded, not compiled,
by a second copy of the package at another path; NUMBA_CACHE_DIR is respected; `vmast warmup`
compiles once and says so, later runs and `vmast shake` load from the cache silently.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import json, numpy as np, vmast
from vmast.drivefile.kinematics import _heun, heun_euler
heun_euler(np.zeros((16, 3)), 0.01)
st = _heun.stats
print(json.dumps({"file": vmast.__file__, "cache_path": st.cache_path,
                  "hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values())}))
"""


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env.update(extra)
    return env


def _probe(cwd: Path, env: dict[str, str]) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=cwd, env=env, check=True,
                         capture_output=True, text=True, timeout=300).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_two_installs_share_one_user_cache(tmp_path: Path) -> None:
    copies = []
    for name in ("clone-a", "clone-b"):
        dst = tmp_path / name
        shutil.copytree(ROOT / "vmast", dst / "vmast",
                        ignore=shutil.ignore_patterns("__pycache__"))
        copies.append(dst)
    cache_home = tmp_path / "xdg-cache"
    env = _env(XDG_CACHE_HOME=str(cache_home))
    first = _probe(copies[0], dict(env, PYTHONPATH=str(copies[0])))
    second = _probe(copies[1], dict(env, PYTHONPATH=str(copies[1])))
    assert first["file"].startswith(str(copies[0])) and second["file"].startswith(str(copies[1]))
    # the first install compiled into the user cache, the second one (another path) loaded it
    assert (first["misses"], first["hits"]) == (1, 0)
    assert (second["misses"], second["hits"]) == (0, 1)
    for r in (first, second):
        assert Path(r["cache_path"]).is_relative_to(cache_home / "vmast" / "numba")
    assert not list(copies[0].rglob("*.nbi")), "nothing may be written into the source tree"


def test_numba_cache_dir_is_respected(tmp_path: Path) -> None:
    env = _env(NUMBA_CACHE_DIR=str(tmp_path / "nc"), XDG_CACHE_HOME=str(tmp_path / "xdg"))
    r1 = _probe(ROOT, env)
    r2 = _probe(ROOT, env)
    assert Path(r1["cache_path"]).is_relative_to(tmp_path / "nc")
    assert (r1["misses"], r2["misses"], r2["hits"]) == (1, 0, 1)
    assert not (tmp_path / "xdg").exists()


@pytest.mark.slow
def test_warmup_compiles_once_and_shake_then_loads(tmp_path: Path) -> None:
    """`vmast warmup` on an empty cache compiles and says so; afterwards neither it nor
    `vmast shake` compiles or prints the first-run line."""
    env = _env(NUMBA_CACHE_DIR=str(tmp_path / "nc"), NUMBA_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "vmast.cli"]
    first = subprocess.run(cmd + ["warmup"], cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=900, check=True)
    assert "compiling the solver (first run only" in first.stderr
    assert "solver kernels compiled in" in first.stdout
    again = subprocess.run(cmd + ["warmup"], cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=300, check=True)
    assert "compiling" not in again.stderr
    assert "loaded from the cache" in again.stdout

    import numpy as np

    from vmast.io import ChannelSet, write_timeseries
    t = np.arange(1024) / 512.0
    data = np.column_stack([np.sin(2 * np.pi * (3 + k) * t) for k in range(9)])
    drive = ChannelSet.from_array(data, [f"{m}_{a}" for m in "ABC" for a in "xyz"], "mm",
                                  1 / 512.0, name="d")
    write_timeseries(tmp_path / "d.csv", drive)
    for method in ("accurate", "heun"):
        r = subprocess.run(cmd + ["shake", str(tmp_path / "d.csv"), "--powertrain",
                                  str(ROOT / "examples/pf24/powertrain.toml"), "--method",
                                  method, "--out", str(tmp_path / method)], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        assert "compiling the solver" not in r.stderr
    # and an empty cache makes `vmast shake` say it is compiling
    env2 = dict(env, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    from vmast.cli._common import note_first_compile  # noqa: F401 (importable)
    r = subprocess.run([sys.executable, "-c", "from vmast.cli._common import note_first_compile;"
                        " note_first_compile('shake')"], cwd=ROOT, env=env2,
                       capture_output=True, text=True, timeout=120, check=True)
    assert r.stderr.strip() == "vmast shake: compiling the solver (first run only)…"
