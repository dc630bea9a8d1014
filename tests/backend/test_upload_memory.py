"""A 200 MB upload peaks below 2× its size in server memory (issue 15).

The API runs as its own process (uvicorn, SQLite); its peak resident set (``VmHWM``,
reset through ``/proc/<pid>/clear_refs`` after a warm-up upload) is read after the upload.
RSS counts everything — numpy arrays, Python objects, and the pages of the spooled upload
the parser touched through its mmap — so it is the conservative measure. The client
streams the files from disk, in this process.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.backend.factories import sine_dac_files

ROOT = Path(__file__).resolve().parents[2]


def _kib(pid: int, key: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    raise KeyError(key)


def start_api(data_dir: Path, tmp_dir: Path) -> tuple[subprocess.Popen, str]:
    """A real API process (uvicorn, SQLite in ``data_dir``, spooled uploads in ``tmp_dir``)
    answering on a free port; returns the process and its URL."""
    import httpx

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {k: v for k, v in os.environ.items() if not k.startswith("VMAST_")}
    env.update({"VMAST_DATA_DIR": str(data_dir), "VMAST_MAX_UPLOAD_MB": "1024",
                "TMPDIR": str(tmp_dir)})
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "backend.app:create_app",
                             "--factory", "--host", "127.0.0.1", "--port", str(port),
                             "--log-level", "warning"], cwd=ROOT, env=env)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            httpx.get(f"{url}/api/health")
            return proc, url
        except httpx.TransportError:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)


@pytest.fixture
def api_process(tmp_path):
    proc, url = start_api(tmp_path / "d", tmp_path)
    try:
        yield proc, url
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def _write_dac_event(folder: Path, *, n_channels: int, n: int) -> list[Path]:
    from vmast.io.channel import Channel
    from vmast.io.dac import dac_bytes

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    t = np.arange(n) / 2048.0
    for k in range(1, n_channels + 1):
        c = Channel(name=f"ch{k}", units="g", dt=1 / 2048, data=np.sin(2 * np.pi * k * t))
        p = folder / f"big_{k}.dac"
        p.write_bytes(dac_bytes(c))
        paths.append(p)
        del c
    return paths


def test_200_mb_dac_upload_peaks_below_twice_its_size(api_process, tmp_path):
    import httpx

    proc, url = api_process
    # warm-up: imports, the database, the first parse
    r = httpx.post(f"{url}/api/events", files=[("files", f) for f in sine_dac_files(n=256)])
    assert r.status_code == 201, r.text
    paths = _write_dac_event(tmp_path / "up", n_channels=9, n=5_830_000)  # 9 × 23.3 MB
    size = sum(p.stat().st_size for p in paths)
    assert size > 200 * 2**20
    Path(f"/proc/{proc.pid}/clear_refs").write_text("5")  # reset the peak (VmHWM)
    base_kib = _kib(proc.pid, "VmRSS")
    handles = [open(p, "rb") for p in paths]  # noqa: SIM115 - closed below
    try:
        r = httpx.post(f"{url}/api/events", timeout=600,
                       files=[("files", (p.name, h, "application/octet-stream"))
                              for p, h in zip(paths, handles, strict=True)])
    finally:
        for h in handles:
            h.close()
    _check_upload(proc, url, r, base_kib, size, "3", "")


def _check_upload(proc, url: str, r, base_kib: int, size: int, channel: str, what: str) -> None:
    """The upload of nine 5 830 000-sample sines was stored, the server's peak stayed below
    twice its size, and channel 3 reads back exactly (float32 samples, as in the files)."""
    import httpx

    assert r.status_code == 201, r.text
    assert r.json()["samples"] == 5_830_000 and len(r.json()["channels"]) == 9
    peak = (_kib(proc.pid, "VmHWM") - base_kib) * 1024
    print(f"upload {size / 2**20:.0f} MB{what}: server peak +{peak / 2**20:.0f} MB "
          f"({peak / size:.2f}× the upload)")
    assert peak < 2 * size, (peak / size)
    ev = r.json()
    r = httpx.get(f"{url}/api/events/{ev['id']}/channels/{channel}?t_start=100&t_end=100.01")
    t = np.asarray(r.json()["t"])
    expect = np.sin(2 * np.pi * 3 * t).astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(r.json()["y"], expect, rtol=0, atol=2e-7)


def test_200_mb_rpc3_upload_peaks_below_twice_its_size(api_process, tmp_path):
    """The same for one RPC III file of nine float32 channels: the parser's pages of the
    spooled upload are dropped channel by channel, as for DAC files."""
    import httpx

    from vmast.io.channel import Channel, ChannelSet
    from vmast.io.rpc3 import write_rpc3

    proc, url = api_process
    r = httpx.post(f"{url}/api/events", files=[("files", f) for f in sine_dac_files(n=256)])
    assert r.status_code == 201, r.text
    n = 5_830_000
    t = np.arange(n) / 2048.0
    path = tmp_path / "big.rsp"
    write_rpc3(path, ChannelSet([Channel(name=f"ch{k}", units="g", dt=1 / 2048,
                                         data=np.sin(2 * np.pi * k * t))
                                 for k in range(1, 10)], name="big"))
    del t
    size = path.stat().st_size
    assert size > 200 * 2**20
    Path(f"/proc/{proc.pid}/clear_refs").write_text("5")  # reset the peak (VmHWM)
    base_kib = _kib(proc.pid, "VmRSS")
    with open(path, "rb") as h:
        r = httpx.post(f"{url}/api/events", timeout=600,
                       files=[("files", (path.name, h, "application/octet-stream"))])
    _check_upload(proc, url, r, base_kib, size, "ch3", " RPC III")
