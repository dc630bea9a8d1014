"""docker-compose.yml is valid (``docker-compose config -q``) and wires the cluster up right;
the worker container's health check works."""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest

from tests.conftest import require_or_skip
from tests.service.helpers import ROOT

COMPOSE = ROOT / "docker-compose.yml"


def _compose(*args: str, token: str | None = "test-token") -> subprocess.CompletedProcess:
    exe = shutil.which("docker-compose")
    require_or_skip(exe is not None, "docker-compose (Debian package docker-compose)")
    env = {k: v for k, v in os.environ.items() if k not in ("VMAST_API_TOKEN", "VMAST_PORT")}
    if token is not None:
        env["VMAST_API_TOKEN"] = token
    return subprocess.run([exe, "-f", str(COMPOSE), *args], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=120)


@pytest.mark.parametrize("token", ["test-token", None])
def test_compose_config_is_valid(token):
    out = _compose("config", "-q", token=token)
    assert out.returncode == 0, out.stderr


def test_compose_services_volumes_and_health_checks():
    services = _compose("config", "--services").stdout.split()
    assert sorted(services) == ["api", "minio", "postgres", "redis", "worker-1", "worker-2"]
    assert "vmast-data" in _compose("config", "--volumes").stdout.split()
    out = _compose("config")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    # split the resolved file into its service blocks (two-space indented names)
    blocks = dict(re.findall(r"(?m)^  ([a-z0-9-]+):\n((?:^    .*\n|^\s*\n)*)", text))
    for name in services:
        assert "healthcheck:" in blocks[name], f"{name} has no health check"
    assert "pg_isready" in blocks["postgres"]
    assert "redis-cli" in blocks["redis"] and "ping" in blocks["redis"]
    assert "curl" in blocks["api"] and "/api/health" in blocks["api"]
    for name in ("api", "worker-1", "worker-2"):
        b = blocks[name]
        assert "VMAST_DATABASE_URL: postgresql+psycopg://" in b
        assert "VMAST_BROKER_URL: redis://" in b
        assert "VMAST_API_TOKEN: test-token" in b
        # results and events in MinIO: the workers need no shared file system
        assert "VMAST_STORAGE_URL: s3://vmast/" in b and "http://minio:9000" in b, name
        assert "AWS_ACCESS_KEY_ID" in b and "AWS_SECRET_ACCESS_KEY" in b
        assert "minio" in b.split("depends_on:")[1], f"{name} does not wait for MinIO"
    assert "vmast-data" in blocks["api"] and "/data" in blocks["api"]
    for name in ("worker-1", "worker-2"):
        assert "- worker" in blocks[name]
        assert "vmast-data" not in blocks[name], f"{name} still needs the shared volume"
    assert "minio/minio" in blocks["minio"] and "minio-data" in blocks["minio"]
    assert "mc" in blocks["minio"] and "ready" in blocks["minio"]
    assert "--workers" in blocks["api"] and "0.0.0.0" in blocks["api"]


def test_dockerfile_installs_the_scale_extras_and_runs_unprivileged():
    text = (ROOT / "Dockerfile").read_text()
    assert '".[scale]"' in text and "USER vmast" in text
    ignore = (ROOT / ".dockerignore").read_text().split()
    assert ".venv" in ignore and ".git" in ignore


def test_worker_health_check(tmp_path, monkeypatch):
    from backend.db import create_all, dispose_engines
    from backend.settings import get_settings
    from worker import health
    from worker.tasks import Heartbeat

    for k in list(os.environ):
        if k.startswith("VMAST_"):
            monkeypatch.delenv(k)
    monkeypatch.setenv("VMAST_DATA_DIR", str(tmp_path))
    settings = get_settings()
    create_all(settings)
    try:
        assert health.main() == 1  # no worker yet
        hb = Heartbeat(settings)
        hb.beat()
        assert health.main() == 0
        hb.stop()  # a cleanly stopped worker removes its row
        assert health.main() == 1
    finally:
        dispose_engines()
