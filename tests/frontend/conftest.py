"""Fixtures for the dashboard tests: the real service (``vmast serve``) and headless Chromium.

The service runs as a subprocess on a free port of 127.0.0.1 with a temporary data directory
and two supervised workers; Chromium is Debian's ``/usr/bin/chromium`` driven by Playwright.
Either missing → skip (or fail under ``VMAST_REQUIRE_SERVICES=1``).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

# ``tests.conftest`` importable with a bare ``pytest`` too (as in tests/backend)
_ROOT = str(Path(__file__).resolve().parents[2])
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

from tests.conftest import ROOT, require_or_skip  # noqa: E402

CHROMIUM = os.environ.get("VMAST_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
ARTIFACTS = ROOT / "test-artifacts"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Service:
    """A running ``vmast serve`` subprocess."""

    def __init__(self, data_dir: Path, *, workers: int = 2, env: dict[str, str] | None = None):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.data_dir = data_dir
        self.log_path = data_dir.parent / f"serve-{self.port}.log"
        exe = Path(sys.executable).with_name("vmast")
        cmd = [str(exe) if exe.exists() else sys.executable, *([] if exe.exists() else ["-m", "vmast"]),
               "serve", "--host", "127.0.0.1", "--port", str(self.port),
               "--data-dir", str(data_dir), "--workers", str(workers), "--log-level", "warning"]
        full_env = {k: v for k, v in os.environ.items() if not k.startswith("VMAST_")
                    or k in ("VMAST_REQUIRE_SERVICES", "VMAST_SHARED_DIR")}
        full_env.update(env or {})
        self._log = open(self.log_path, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=full_env, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True)

    def get(self, path: str, token: str | None = None) -> dict:
        req = urllib.request.Request(self.url + path)
        if token:
            req.add_header("Authorization", f"Bearer {token}")
        with urllib.request.urlopen(req, timeout=5) as r:
            return json.loads(r.read())

    def wait_ready(self, timeout: float = 60.0, *, workers: int = 0, token: str | None = None) -> dict:
        t_end = time.monotonic() + timeout
        last: object = None
        while time.monotonic() < t_end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"vmast serve exited with {self.proc.returncode}:\n{self.log()}")
            try:
                h = self.get("/api/health", token)
                if h.get("status") == "ok" and h.get("workers", 0) >= workers:
                    return h
                last = h
            except Exception as e:  # noqa: BLE001 - not up yet
                last = e
            time.sleep(0.2)
        raise RuntimeError(f"vmast serve not ready after {timeout} s (last: {last}):\n{self.log()}")

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-4000:]
        except OSError:
            return ""

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._log.close()


def chromium_available() -> bool:
    return Path(CHROMIUM).exists() and shutil.which(CHROMIUM) is not None


@pytest.fixture(scope="session")
def chromium():
    require_or_skip(chromium_available(), f"Chromium ({CHROMIUM}; apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        require_or_skip(False, "the playwright Python package")
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield browser
        browser.close()


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    data = tmp_path_factory.mktemp("vmast-dashboard") / "data"
    svc = Service(data, workers=2)
    try:
        svc.wait_ready(90, workers=2)
        yield svc
    finally:
        svc.stop()


@pytest.fixture()
def artifacts() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS
