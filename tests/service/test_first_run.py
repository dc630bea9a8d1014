"""First-run behaviour: a busy port is refused before any worker starts, and job progress
never says "done" before the job is."""

from __future__ import annotations

import socket
import subprocess
import sys

import numpy as np

from backend.services.pipeline import PipelineInputs, run_pipeline
from vmast.config import dump_toml
from vmast.synthetic import make_event


def test_serve_refuses_a_port_in_use(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "vmast.cli", "serve", "--port", str(port),
                            "--data-dir", str(tmp_path / "data"), "--workers", "2"],
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip() == (f"vmast serve: error: port {port} is in use; pass --port N "
                                f"(e.g. --port {port + 1})")
    assert "worker" not in r.stdout.lower()


def test_progress_names_the_stage_and_what_is_left_and_never_says_done(pf24_dir):
    se = make_event(duration_s=4.0, seed=1)
    seen: list[tuple[float, str]] = []
    run_pipeline(PipelineInputs(kind="full", event=se.event, vehicle_toml=dump_toml(se.vehicle),
                                powertrain_toml=(pf24_dir / "powertrain.toml").read_text()),
                 progress=lambda f, m: seen.append((f, m)))
    msgs = [m for _, m in seen]
    assert not any("done" in m.lower() for m in msgs), msgs
    assert all(f < 1.0 for f, _ in seen)
    drive = [m for f, m in seen if f < 0.45]
    assert drive and all(m.startswith("drive file: ") and m.endswith(" · then shaking, fatigue")
                         for m in drive), drive
    assert any(m == "drive file: finished · then shaking, fatigue" for m in msgs)
    assert any(m.startswith("shaking: ") and m.endswith("· then fatigue") for m in msgs)
    assert msgs[-1] == "results computed · then writing results"
    assert np.all(np.diff([f for f, _ in seen]) >= -1e-12)
