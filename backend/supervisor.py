"""``vmast serve``: the API plus a supervised pool of worker processes, on one machine.

:class:`WorkerSupervisor` keeps ``n`` worker processes alive — each a separate OS process
running ``python -m vmast.cli worker`` (Celery, ``solo`` pool, one job at a time, so its pid
is the one doing the work) — and restarts any that dies (with a back-off when one keeps
dying at start-up). The workers receive the server's settings through ``VMAST_*``
environment variables, die with the server (Linux ``PR_SET_PDEATHSIG``), and are stopped
on shutdown: SIGTERM (Celery's warm shutdown finishes the current job), then SIGKILL after
``grace_s``; a job cut short that way is re-run by the reaper on the next start.

:func:`serve` builds the app with :func:`backend.app.create_app`, puts the supervisor on
``app.state.supervisor`` (``/api/health`` lists ``supervisor.pids()``), runs the reaper in
a thread, and runs uvicorn in the foreground until SIGINT/SIGTERM.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from backend.settings import Settings

__all__ = ["WorkerSupervisor", "serve", "settings_env", "WORKER_THREAD_VARS"]

#: thread-pool sizes set to 1 in supervised worker processes (unless already set)
WORKER_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                      "NUMBA_NUM_THREADS")

log = logging.getLogger("vmast.serve")


def settings_env(settings: Settings) -> dict[str, str]:
    """The ``VMAST_*`` environment variables that rebuild ``settings`` in a child process."""
    env: dict[str, str] = {}
    for name in type(settings).model_fields:
        value = getattr(settings, name)
        if value is None:
            continue
        if isinstance(value, Path):
            text = str(value.resolve())
        elif isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, list | dict | tuple):
            text = json.dumps(value)
        else:
            text = str(value)
        env[f"VMAST_{name.upper()}"] = text
    return env


class _Slot:
    def __init__(self, index: int) -> None:
        self.index = index
        self.proc: subprocess.Popen[bytes] | None = None
        self.started = 0.0
        self.delay = 0.0
        self.next_start = 0.0
        self.log: IO[bytes] | None = None


class WorkerSupervisor:
    """Keeps ``n_workers`` worker processes running until :meth:`stop`.

    Parameters
    ----------
    settings
        Settings passed to the workers (through the environment).
    n_workers
        Number of worker processes.
    log_dir
        Each worker's output goes to ``log_dir/worker-<i>.log`` (appended); default
        ``<data_dir>/logs``.
    grace_s
        Time a worker gets to finish its job on shutdown before it is killed [s].
    reap_in_workers
        Let the workers run the reaper too (``vmast serve`` runs its own).
    """

    #: a worker that dies sooner than this after its start is restarted with a back-off [s]
    EARLY_DEATH_S = 5.0
    MAX_DELAY_S = 30.0

    def __init__(self, settings: Settings, n_workers: int = 2, *, log_dir: Path | None = None,
                 grace_s: float = 10.0, loglevel: str = "INFO",
                 reap_in_workers: bool = False) -> None:
        if n_workers < 0:
            raise ValueError(f"workers = {n_workers}: must be 0 or more")
        self.settings = settings
        self.n_workers = n_workers
        self.log_dir = Path(log_dir) if log_dir is not None else settings.data_dir / "logs"
        self.grace_s = grace_s
        self.loglevel = loglevel
        self.reap_in_workers = reap_in_workers
        self.restarts = 0
        self._slots = [_Slot(i) for i in range(n_workers)]
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None

    # -- processes -----------------------------------------------------------------------
    def command(self) -> list[str]:
        cmd = [sys.executable, "-m", "vmast.cli", "worker", "--loglevel", self.loglevel,
               "--parent-pid", str(os.getpid())]
        if not self.reap_in_workers:
            cmd.append("--no-reap")
        return cmd

    def _env(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("VMAST_")}
        env.update(settings_env(self.settings))
        env.setdefault("PYTHONUNBUFFERED", "1")
        # one job per worker process and one worker per core: each worker computes on one
        # thread, so N workers do not oversubscribe N cores with N × N BLAS/OpenMP threads
        # (an explicit setting in the environment wins)
        for var in WORKER_THREAD_VARS:
            env.setdefault(var, "1")
        return env

    def _spawn(self, slot: _Slot) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        if slot.log is None:
            slot.log = open(self.log_dir / f"worker-{slot.index}.log", "ab")  # noqa: SIM115
        slot.proc = subprocess.Popen(self.command(), env=self._env(), stdin=subprocess.DEVNULL,
                                     stdout=slot.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        slot.started = time.monotonic()
        log.info("worker %d started (pid %d)", slot.index, slot.proc.pid)

    def pids(self) -> list[int]:
        """Pids of the worker processes alive now."""
        with self._lock:
            return [s.proc.pid for s in self._slots
                    if s.proc is not None and s.proc.poll() is None]

    # -- supervision ---------------------------------------------------------------------
    def start(self) -> WorkerSupervisor:
        """Start the workers and the thread that restarts them; return once they run.

        Every worker is spawned, restarted and stopped by that one thread: Linux ties
        ``PR_SET_PDEATHSIG`` to the thread that forked a child, so the thread lives until
        its children are gone.
        """
        ready = threading.Event()
        self._thread = threading.Thread(target=self._watch, args=(ready,),
                                        name="vmast-supervisor", daemon=True)
        self._thread.start()
        ready.wait(timeout=30)
        return self

    def _watch(self, ready: threading.Event) -> None:
        try:
            with self._lock:
                for slot in self._slots:
                    self._spawn(slot)
        finally:
            ready.set()
        while not self._stopping.wait(0.2):
            with self._lock:
                now = time.monotonic()
                for slot in self._slots:
                    if slot.proc is None:
                        if now >= slot.next_start:
                            self._spawn(slot)
                        continue
                    code = slot.proc.poll()
                    if code is None:
                        if now - slot.started > self.EARLY_DEATH_S:
                            slot.delay = 0.0
                        continue
                    early = now - slot.started < self.EARLY_DEATH_S
                    slot.delay = min(self.MAX_DELAY_S, max(1.0, 2 * slot.delay)) if early else 0.0
                    log.warning("worker %d (pid %d) exited with status %s: restarting%s",
                                slot.index, slot.proc.pid, code,
                                f" in {slot.delay:.0f} s" if slot.delay else "")
                    slot.proc = None
                    slot.next_start = now + slot.delay
                    self.restarts += 1
                    if not slot.delay:
                        self._spawn(slot)
        self._terminate_all()

    def _terminate_all(self) -> None:
        with self._lock:
            procs = [s.proc for s in self._slots if s.proc is not None]
            for p in procs:
                if p.poll() is None:
                    try:
                        p.send_signal(signal.SIGTERM)
                    except ProcessLookupError:
                        pass
            deadline = time.monotonic() + self.grace_s
            for p in procs:
                try:
                    p.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    log.warning("worker pid %d did not stop in %.0f s: killing it", p.pid,
                                self.grace_s)
                    p.kill()
                    p.wait(timeout=10)
            for s in self._slots:
                s.proc = None
                if s.log is not None:
                    s.log.close()
                    s.log = None

    def stop(self) -> None:
        """Stop the workers: SIGTERM, then SIGKILL after ``grace_s``; wait for them."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=self.grace_s + 20)
            self._thread = None


class _Terminated(Exception):
    """SIGTERM received: shut down like on Ctrl+C."""


def _raise_terminated(signum: int, frame: Any) -> None:
    raise _Terminated()


def serve(settings: Settings, *, workers: int = 2, demo: bool = False,
          log_level: str = "info", grace_s: float = 10.0) -> int:
    """Run the API and ``workers`` supervised worker processes until SIGINT/SIGTERM."""
    import uvicorn

    from backend.app import create_app
    from backend.db import create_all
    from backend.reaper import ReaperThread

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise_terminated)
    logging.basicConfig(level=getattr(logging, log_level.upper(), logging.INFO),
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    settings.ensure_dirs()
    create_all(settings)
    app = create_app(settings)
    supervisor = WorkerSupervisor(settings, workers, grace_s=grace_s)
    app.state.supervisor = supervisor
    reaper: ReaperThread | None = None
    try:
        supervisor.start()
        reaper = ReaperThread(settings).start()
        server = uvicorn.Server(uvicorn.Config(app, host=settings.host, port=settings.port,
                                               log_level=log_level, lifespan="on"))
        url = f"http://{_url_host(settings.host)}:{settings.port}/"
        print(f"VMAST on {url}  ({workers} worker process{'es' if workers != 1 else ''}: pids "
              f"{', '.join(map(str, supervisor.pids())) or '-'}; data in "
              f"{settings.data_dir.resolve()}; logs in {supervisor.log_dir.resolve()})",
              flush=True)
        # the pages' plotly.min.js, the upload path's imports and kernels and the job
        # queue's app, while the workers start (best effort)
        from backend.warmup import warm_api

        threading.Thread(target=warm_api, args=(settings, app), name="vmast-warm-up",
                         daemon=True).start()
        if demo:
            threading.Thread(target=_demo_when_up, args=(settings, server, url),
                             name="vmast-demo", daemon=True).start()
        server.run()
    except (KeyboardInterrupt, _Terminated):
        pass
    finally:
        print("VMAST: stopping workers", file=sys.stderr, flush=True)
        if reaper is not None:
            reaper.stop()
        supervisor.stop()
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
    return 0


def _url_host(host: str) -> str:
    if host in ("0.0.0.0", "::", ""):
        return "127.0.0.1"
    return f"[{host}]" if ":" in host else host


# -- the demo ----------------------------------------------------------------------------

DEMO_DURATION_S = 30.0
DEMO_NAME = "demo (synthetic, PF 2.4)"


def _demo_when_up(settings: Settings, server: Any, url: str) -> None:
    try:   # the event's files are made while the server starts, not after
        event_dir = _demo_files(settings)
    except Exception as e:
        print(f"VMAST demo: could not make the demo event: {e}", file=sys.stderr, flush=True)
        return
    for _ in range(600):
        if getattr(server, "started", False):
            break
        time.sleep(0.1)
    else:
        return
    try:
        job_id = load_demo(settings, url, event_dir=event_dir)
    except Exception as e:  # the server keeps running without the demo
        print(f"VMAST demo: could not load the demo event: {e}", file=sys.stderr, flush=True)
        return
    print(f"VMAST demo: synthetic event with the PF 2.4 vehicle and powertrain, job {job_id}: "
          f"{url}jobs/{job_id}", flush=True)


class _Api:
    """A minimal JSON client for the demo (standard library only: ``vmast serve`` must not
    need the test tools)."""

    def __init__(self, url: str, token: str | None) -> None:
        self.url = url
        self.headers = {"Authorization": f"Bearer {token}"} if token else {}

    def call(self, method: str, path: str, *, body: bytes | None = None,
             content_type: str | None = None) -> Any:
        import urllib.error
        import urllib.request

        headers = dict(self.headers)
        if content_type:
            headers["Content-Type"] = content_type
        req = urllib.request.Request(self.url + path, data=body, method=method, headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=120) as r:
                return json.loads(r.read() or b"null")
        except urllib.error.HTTPError as e:
            detail = e.read().decode("utf-8", "replace")[:500]
            raise RuntimeError(f"{method} /{path}: HTTP {e.code}: {detail}") from None

    def upload(self, path: str, fields: dict[str, str], files: list[Path]) -> Any:
        import uuid

        boundary = f"vmast-{uuid.uuid4().hex}"
        parts: list[bytes] = []
        for k, v in fields.items():
            parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n'
                         f"{v}\r\n".encode())
        for p in files:
            parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="files"; '
                         f'filename="{p.name}"\r\nContent-Type: application/octet-stream'
                         "\r\n\r\n".encode() + p.read_bytes() + b"\r\n")
        parts.append(f"--{boundary}--\r\n".encode())
        return self.call("POST", path, body=b"".join(parts),
                         content_type=f"multipart/form-data; boundary={boundary}")


def _demo_files(settings: Settings, *, duration_s: float = DEMO_DURATION_S) -> Path:
    """Write the demo's synthetic event (DAC files) under the data directory."""
    from vmast.config import load_vehicle
    from vmast.synthetic import make_event, write_event

    root = Path(__file__).resolve().parents[1] / "examples" / "pf24"
    folder = settings.data_dir / "demo"
    folder.mkdir(parents=True, exist_ok=True)
    synthetic = make_event(duration_s=duration_s, seed=0,
                           vehicle=load_vehicle(root / "vehicle.toml"))
    return Path(write_event(folder, synthetic, name="demo_synthetic"))


def load_demo(settings: Settings, url: str, *, duration_s: float = DEMO_DURATION_S,
              event_dir: Path | None = None) -> int:
    """Upload a synthetic event and the PF 2.4 setups through the API; queue a ``full`` job.

    Goes through the public API (as a first-time user's browser would), so the demo shows
    exactly what any upload does. On a data directory that already holds the demo, returns
    its job instead of adding another. Returns the job id.
    """
    api = _Api(url, settings.api_token)
    demo_events = {e["id"] for e in api.call("GET", "api/events") if e.get("name") == DEMO_NAME}
    if demo_events:
        jobs = [j for j in api.call("GET", "api/jobs") if j.get("event_id") in demo_events
                and j.get("kind") == "full" and j.get("status") not in ("failed", "cancelled")]
        if jobs:
            return int(max(j["id"] for j in jobs))

    root = Path(__file__).resolve().parents[1] / "examples" / "pf24"
    if event_dir is None:
        event_dir = _demo_files(settings, duration_s=duration_s)
    event = api.upload("api/events", {"name": DEMO_NAME},
                       sorted(event_dir.glob("demo_synthetic_*.dac")))
    ids = {}
    for kind, fname in (("vehicles", "vehicle.toml"), ("powertrains", "powertrain.toml")):
        ids[kind] = api.call("POST", f"api/{kind}", body=(root / fname).read_bytes(),
                             content_type="application/toml")["id"]
    batch = api.call("POST", "api/jobs", body=json.dumps({
        "kind": "full", "event_ids": [event["id"]], "vehicle_id": ids["vehicles"],
        "powertrain_ids": [ids["powertrains"]]}).encode(), content_type="application/json")
    return int(batch["jobs"][0]["id"])
