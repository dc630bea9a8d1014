"""Token, settings refusal, CORS, security headers, health and pages."""

from __future__ import annotations

import pytest

from tests.backend.factories import sine_dac_files, upload_event
from vmast.errors import ConfigError


def test_unsafe_settings_are_refused(tmp_path, monkeypatch):
    from backend.settings import get_settings

    with pytest.raises(ConfigError, match="0.0.0.0.*API token"):
        get_settings(data_dir=tmp_path, host="0.0.0.0")
    monkeypatch.setenv("VMAST_HOST", "192.168.1.20")
    with pytest.raises(ConfigError, match="192.168.1.20"):
        get_settings(data_dir=tmp_path)
    monkeypatch.setenv("VMAST_API_TOKEN", "s3cret")
    s = get_settings(data_dir=tmp_path)
    assert s.host == "192.168.1.20" and s.api_token == "s3cret"
    assert get_settings(data_dir=tmp_path, host="::1", api_token="").api_token is None
    with pytest.raises(ConfigError, match="VMAST_PORT"):
        get_settings(data_dir=tmp_path, port=70000)


def test_settings_defaults_from_environment(tmp_path, monkeypatch):
    from backend.settings import get_settings

    monkeypatch.setenv("VMAST_DATA_DIR", str(tmp_path / "d"))
    s = get_settings()
    assert s.database_url == f"sqlite:///{(tmp_path / 'd' / 'vmast.db').as_posix()}"
    assert s.broker_url == "filesystem://" and s.host == "127.0.0.1"
    assert s.results_dir == tmp_path / "d" / "results"
    assert s.broker_transport_options()["polling_interval"] == pytest.approx(0.1)
    assert s.max_upload_mb == 512 and s.cors_origins == []
    monkeypatch.setenv("VMAST_DATABASE_URL", "postgresql+psycopg://u@h/db")
    monkeypatch.setenv("VMAST_BROKER_URL", "redis://127.0.0.1:6379/3")
    s = get_settings()
    assert s.database_url == "postgresql+psycopg://u@h/db" and s.broker_transport_options() == {}


def test_token_required_on_every_api_call(make_client):
    client = make_client(api_token="right-token")
    for path in ("/api/health", "/api/events", "/api/jobs", "/api/vehicles"):
        r = client.get(path)
        assert r.status_code == 401, path
        assert r.headers["www-authenticate"] == "Bearer"
        assert client.get(path, headers={"Authorization": "Bearer wrong"}).status_code == 401
        assert client.get(path, headers={"Authorization": "Basic right-token"}).status_code \
            == 401
        assert client.get(path, headers={"Authorization": "Bearer right-token"}).status_code \
            == 200
    r = upload_event(client, sine_dac_files(n=64, n_channels=1))
    assert r.status_code == 401
    ok = upload_event(client, sine_dac_files(n=64, n_channels=1),
                      headers={"Authorization": "Bearer right-token"})
    assert ok.status_code == 201
    # pages themselves are public (they carry no data; the API calls do)
    assert client.get("/static/vendor/plotly.min.js").status_code == 200


def test_no_token_on_loopback_default(client):
    assert client.get("/api/health").status_code == 200


def test_health(client):
    h = client.get("/api/health").json()
    assert h.pop("free_mb") > 0
    assert h == {"status": "ok", "database": "ok", "broker": "ok (filesystem)", "workers": 0,
                 "worker_pids": [], "disk": "ok"}


def test_health_counts_live_workers_and_supervised_pids(client, settings):
    from datetime import timedelta

    from backend.db import session_scope
    from backend.models import WorkerHeartbeat, utcnow

    with session_scope(settings) as s:
        s.add(WorkerHeartbeat(worker_id="w1", pid=11, hostname="h", last_seen=utcnow()))
        s.add(WorkerHeartbeat(worker_id="w2", pid=12, hostname="h",
                              last_seen=utcnow() - timedelta(seconds=600)))

    class Sup:
        def pids(self):
            return [4242, 4343]

    client.app.state.supervisor = Sup()
    h = client.get("/api/health").json()
    assert h["workers"] == 1 and h["worker_pids"] == [4242, 4343]


def test_health_reports_an_unreachable_broker(make_client):
    client = make_client(broker_url="redis://127.0.0.1:1/0")
    h = client.get("/api/health").json()
    assert h["status"] == "degraded" and h["broker"].startswith("unavailable")


def test_security_headers_and_closed_cors(client):
    r = client.get("/static/vendor/plotly.min.js")
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["x-frame-options"] == "DENY"
    assert r.headers["referrer-policy"] == "same-origin"
    csp = r.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "frame-ancestors 'none'" in csp
    assert "unsafe-eval" not in csp
    r = client.get("/api/health", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in r.headers
    r = client.options("/api/health", headers={"Origin": "https://evil.example",
                                               "Access-Control-Request-Method": "GET"})
    assert "access-control-allow-origin" not in r.headers


def test_cors_opens_only_for_configured_origins(make_client):
    client = make_client(cors_origins=["http://dash.local:9000"])
    r = client.get("/api/health", headers={"Origin": "http://dash.local:9000"})
    assert r.headers["access-control-allow-origin"] == "http://dash.local:9000"
    r = client.get("/api/health", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in r.headers


def test_cors_preflight_with_a_token(make_client):
    client = make_client(cors_origins=["http://dash.local:9000"], api_token="tok")
    r = client.options("/api/events", headers={"Origin": "http://dash.local:9000",
                                               "Access-Control-Request-Method": "POST",
                                               "Access-Control-Request-Headers":
                                                   "authorization"})
    assert r.status_code == 200
    assert r.headers["access-control-allow-origin"] == "http://dash.local:9000"
    r = client.get("/api/events", headers={"Origin": "http://dash.local:9000"})
    assert r.status_code == 401
    r = client.get("/api/events", headers={"Origin": "http://dash.local:9000",
                                           "Authorization": "Bearer tok"})
    assert r.status_code == 200 and r.json() == []


def test_pages_and_static(make_client, tmp_path):
    fe = tmp_path / "fe"
    (fe / "js").mkdir(parents=True)
    (fe / "index.html").write_text("<h1>index</h1>")
    (fe / "job.html").write_text("<h1>job</h1>")
    (fe / "js" / "app.js").write_text("console.log(1)")
    (tmp_path / "secret.txt").write_text("nope")
    client = make_client(frontend_dir=fe)
    assert client.get("/").text == "<h1>index</h1>"
    assert client.get("/jobs/17").text == "<h1>job</h1>"
    assert client.get("/jobs/abc").status_code == 422
    r = client.get("/compare", params={"job_ids": "1,2"})
    assert r.status_code == 404 and "compare.html" in r.json()["detail"]
    assert client.get("/static/js/app.js").text == "console.log(1)"
    assert client.get("/static/../secret.txt").status_code == 404
    assert client.get("/static/%2e%2e/secret.txt").status_code == 404
    js = client.get("/static/vendor/plotly.min.js")
    assert js.status_code == 200 and "plotly" in js.text[:2000].lower()
    assert "javascript" in js.headers["content-type"]
    assert client.get("/api/nope").status_code == 404
    assert "/api/events" in client.get("/openapi.json").json()["paths"]


def test_health_with_a_real_redis_broker(make_client):
    import socket

    from tests.conftest import require_or_skip

    try:
        socket.create_connection(("127.0.0.1", 6379), timeout=1).close()
        up = True
    except OSError:
        up = False
    require_or_skip(up, "Redis at 127.0.0.1:6379")
    client = make_client(broker_url="redis://127.0.0.1:6379/0")
    h = client.get("/api/health").json()
    assert h["broker"] == "ok" and h["status"] == "ok"


def test_uvicorn_factory_mode_serves_the_api(tmp_path):
    """``uvicorn backend.app:create_app --factory`` with settings from the environment."""
    import os
    import socket
    import subprocess
    import sys
    import time
    from pathlib import Path

    import httpx

    root = Path(__file__).resolve().parents[2]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "VMAST_DATA_DIR": str(tmp_path / "d"), "VMAST_API_TOKEN": "tok"}
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "backend.app:create_app",
                             "--factory", "--host", "127.0.0.1", "--port", str(port),
                             "--log-level", "warning"], cwd=root, env=env)
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 30
        while True:
            try:
                r = httpx.get(f"{url}/api/health", headers={"Authorization": "Bearer tok"})
                break
            except httpx.TransportError:
                assert proc.poll() is None and time.monotonic() < deadline
                time.sleep(0.1)
        assert r.status_code == 200 and r.json()["database"] == "ok"
        assert httpx.get(f"{url}/api/health").status_code == 401
        files = sine_dac_files(n=128, n_channels=3)
        r = httpx.post(f"{url}/api/events", files=[("files", f) for f in files],
                       headers={"Authorization": "Bearer tok"})
        assert r.status_code == 201, r.text
        assert (tmp_path / "d" / "vmast.db").is_file()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_api_docs_work_offline(client):
    """/docs serves Swagger UI and its assets from the installed package, never a CDN."""
    page = client.get("/docs")
    assert page.status_code == 200
    assert "/docs/assets/swagger-ui-bundle.js" in page.text
    for asset in ("swagger-ui-bundle.js", "swagger-ui.css"):
        r = client.get(f"/docs/assets/{asset}")
        assert r.status_code == 200 and len(r.content) > 10_000
    assert "cdn.jsdelivr" not in page.text and "unpkg" not in page.text
