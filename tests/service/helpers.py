"""Helpers of the real-worker tests: a ``vmast serve`` subprocess and its HTTP client."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PF24 = ROOT / "examples" / "pf24"
HEARTBEAT_S = 0.5
STALE_AFTER_S = 5.0
START_TIMEOUT_S = 120.0  # a loaded 2-core machine imports the stack slowly


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True,
                         text=True).stdout
    return [int(x) for x in out.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purposes
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


class Service:
    """A running ``vmast serve`` and an HTTP client for it."""

    def __init__(self, proc: subprocess.Popen, url: str, data_dir: Path, log: Path) -> None:
        import httpx

        self.proc = proc
        self.url = url
        self.data_dir = data_dir
        self.log = log
        self.client = httpx.Client(base_url=url, timeout=60.0)
        self._setups: tuple[int, int] | None = None
        self.worker_pids_seen: set[int] = set()

    # -- diagnostics ---------------------------------------------------------------------
    def logs(self, tail: int = 60) -> str:
        parts = []
        for p in [self.log, *sorted((self.data_dir / "logs").glob("*.log"))]:
            try:
                lines = p.read_text(errors="replace").splitlines()[-tail:]
            except OSError:
                continue
            parts.append(f"--- {p.name}\n" + "\n".join(lines))
        return "\n".join(parts)

    # -- API helpers ---------------------------------------------------------------------
    def health(self) -> dict:
        r = self.client.get("/api/health")
        r.raise_for_status()
        h = r.json()
        self.worker_pids_seen.update(h["worker_pids"])
        return h

    def wait_workers(self, n: int, *, timeout: float = START_TIMEOUT_S) -> dict:
        """Wait until ``n`` workers are live (heartbeats) and supervised (pids)."""
        deadline = time.monotonic() + timeout
        h: dict = {}
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"vmast serve exited ({self.proc.returncode}):\n"
                                     + self.logs())
            try:
                h = self.health()
                if h["workers"] >= n and len(h["worker_pids"]) >= n:
                    return h
            except Exception:
                pass
            time.sleep(0.25)
        raise AssertionError(f"{n} workers not live after {timeout:.0f} s (last health {h}):\n"
                             + self.logs())

    def upload_event(self, folder: Path, name: str) -> int:
        files = sorted(folder.glob(f"{name}_*.dac"))
        assert files, f"no DAC files for {name} in {folder}"
        r = self.client.post("/api/events", data={"name": name},
                             files=[("files", (p.name, p.read_bytes(),
                                               "application/octet-stream")) for p in files])
        assert r.status_code == 201, r.text
        return int(r.json()["id"])

    def setups(self) -> tuple[int, int]:
        if self._setups is None:
            ids = []
            for kind, fname in (("vehicles", "vehicle.toml"), ("powertrains", "powertrain.toml")):
                r = self.client.post(f"/api/{kind}", content=(PF24 / fname).read_bytes(),
                                     headers={"Content-Type": "application/toml"})
                assert r.status_code == 201, r.text
                ids.append(int(r.json()["id"]))
            self._setups = (ids[0], ids[1])
        return self._setups

    def submit(self, event_ids: list[int], *, kind: str = "full") -> list[int]:
        vehicle_id, powertrain_id = self.setups()
        r = self.client.post("/api/jobs", json={"kind": kind, "event_ids": event_ids,
                                                "vehicle_id": vehicle_id,
                                                "powertrain_ids": [powertrain_id]})
        assert r.status_code == 202, r.text
        return [int(j["id"]) for j in r.json()["jobs"]]

    def job(self, job_id: int) -> dict:
        r = self.client.get(f"/api/jobs/{job_id}")
        r.raise_for_status()
        return r.json()

    def wait_jobs(self, job_ids: list[int], *, timeout: float) -> list[dict]:
        deadline = time.monotonic() + timeout
        jobs: list[dict] = []
        wanted = set(job_ids)
        while time.monotonic() < deadline:
            # one request per poll: per-job polling would steal the workers' CPU
            r = self.client.get("/api/jobs", params={"limit": 10_000})
            r.raise_for_status()
            by_id = {j["id"]: j for j in r.json() if j["id"] in wanted}
            jobs = [by_id[j] for j in job_ids if j in by_id]
            if len(jobs) == len(job_ids) and all(
                    j["status"] in ("succeeded", "failed", "cancelled") for j in jobs):
                return jobs
            time.sleep(0.25)
        states = {j["id"]: (j["status"], j["message"]) for j in jobs}
        raise AssertionError(f"jobs not finished after {timeout:.0f} s: {states}\n" + self.logs())

    # -- shutdown ------------------------------------------------------------------------
    def stop(self) -> None:
        """SIGTERM the server; it must exit and leave no worker process behind."""
        self.client.close()
        children = _children(self.proc.pid)
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
                raise AssertionError("vmast serve did not stop within 60 s of SIGTERM:\n"
                                     + self.logs()) from None
            assert self.proc.returncode == 0, \
                f"vmast serve exited with {self.proc.returncode} on SIGTERM:\n" + self.logs()
        time.sleep(0.5)
        left = [p for p in {*children, *self.worker_pids_seen} if _alive(p)]
        for p in left:
            os.kill(p, signal.SIGKILL)
        assert not left, f"worker processes left behind after shutdown: {left}"


