"""S3-compatible object storage, tested against a real local S3 endpoint: ``moto_server``
(the ``moto[server]`` package) run as its own process speaking the S3 HTTP protocol.

* the store itself: put / ranged get / stat / list / delete round trips;
* a real ``vmast serve`` with a real worker process and ``VMAST_STORAGE_URL=s3://…``: an
  uploaded event and a full job's results live in the bucket only (nothing under the data
  directory, so workers on other hosts need no shared file system), plot envelopes and
  downloads read them back, disk use matches the bucket's object sizes, deletion removes
  the objects.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import require_or_skip
from tests.service.helpers import free_port

BUCKET = "vmast-test"
CREDS = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing",
         "AWS_DEFAULT_REGION": "us-east-1"}


@pytest.fixture(scope="module")
def s3_endpoint(tmp_path_factory):
    exe = shutil.which("moto_server") or str(Path(sys.executable).parent / "moto_server")
    require_or_skip(Path(exe).exists(), "moto_server (pip install 'moto[server]')")
    port = free_port()
    log = tmp_path_factory.mktemp("moto") / "moto.log"
    with open(log, "wb") as fh:
        proc = subprocess.Popen([exe, "-H", "127.0.0.1", "-p", str(port)], stdout=fh,
                                stderr=subprocess.STDOUT, env={**os.environ, **CREDS})
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            httpx.get(url, timeout=1.0)
            break
        except httpx.HTTPError:
            time.sleep(0.2)
    else:
        proc.kill()
        raise AssertionError("moto_server did not start:\n" + log.read_text())
    yield url
    proc.terminate()
    proc.wait(timeout=10)


@pytest.fixture
def s3_env(monkeypatch, s3_endpoint):
    for k, v in CREDS.items():
        monkeypatch.setenv(k, v)
    return s3_endpoint


def _objects(endpoint, prefix=""):
    from backend.store import S3Store

    return {o.key: o.size for o in S3Store(BUCKET, endpoint_url=endpoint).list(prefix)}


def test_s3_store_round_trips(s3_env, tmp_path):
    from backend.settings import get_settings
    from backend.store import get_store, put_content

    st = get_settings(data_dir=tmp_path, storage_url=f"s3://{BUCKET}/unit",
                      s3_endpoint_url=s3_env)
    store = get_store(st)
    data = bytes(range(256)) * 1000
    key, h = put_content(st, "results", data, ".bin")
    assert key == f"results/{h[:2]}/{h}.bin"
    assert store.get(key) == data
    assert store.get_range(key, 1000, 300) == data[1000:1300]
    assert store.stat(key).size == len(data)
    assert [o.key for o in store.list("results/")] == [key]
    assert store.delete(key) and store.stat(key) is None and not store.delete(key)
    with pytest.raises(FileNotFoundError):
        store.get(key)
    assert not any(tmp_path.rglob("*.bin"))


@pytest.mark.services
def test_a_real_service_keeps_everything_in_the_bucket(s3_env, start_service, event_factory):
    prefix = f"svc{os.getpid()}"
    svc = start_service(workers=1, env={**CREDS, "VMAST_STORAGE_URL": f"s3://{BUCKET}/{prefix}",
                                        "VMAST_S3_ENDPOINT_URL": s3_env})
    folder, name = event_factory(duration_s=10.0, seed=3)
    ev = svc.upload_event(folder, name)
    [jid] = svc.submit([ev], kind="full")
    [job] = svc.wait_jobs([jid], timeout=240)
    assert job["status"] == "succeeded", job
    objs = _objects(s3_env, prefix + "/")
    assert sum(k.startswith(f"{prefix}/results/") for k in objs) == 3  # drive, loads, summary
    assert sum(k.startswith(f"{prefix}/events/") for k in objs) == 1
    # nothing under the data directory: a worker elsewhere needs no shared file system
    for folder_name in ("results", "events"):
        assert not [p for p in (svc.data_dir / folder_name).rglob("*") if p.is_file()]

    c = svc.client
    env = c.get(f"/api/jobs/{jid}/channels/loads/F_A_z", params={"max_points": 200}).json()
    assert env["envelope"] and len(env["y"]) <= 200 and env["stats"]["max"] == max(env["y"])
    full = c.get(f"/api/jobs/{jid}/channels/drive/A_z").json()
    assert full["n"] == full["samples"] == len(full["y"])
    r = c.get(f"/api/jobs/{jid}/download", params={"what": "loads", "format": "csv"})
    assert r.status_code == 200 and b"F_A_z" in r.content
    assert c.get(f"/api/jobs/{jid}/channels/motion/roll").status_code == 200
    u = c.get(f"/api/jobs/{jid}/usage").json()
    assert u["bytes"] == sum(v for k, v in objs.items() if k.startswith(f"{prefix}/results/"))
    assert c.get("/api/storage").json()["kind"] == "s3"
    r = c.delete(f"/api/events/{ev}", params={"with_jobs": "true"})
    assert r.status_code == 204, r.text
    assert _objects(s3_env, prefix + "/") == {}
