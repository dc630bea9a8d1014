"""The closed default (issue 15): unknown Host names → 400, cross-site changes → 403.

The same rules in a real browser: ``tests/frontend/test_cross_origin.py``.
"""

from __future__ import annotations

import pytest

from tests.backend.factories import sine_dac_files, upload_event


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8000", "127.0.0.1.evil.example",
                                  "localhost.evil.example", "10.0.0.5", ""])
def test_rebinding_host_is_refused(client, host):
    for method, path in (("GET", "/api/events"), ("GET", "/"), ("POST", "/api/vehicles"),
                         ("GET", "/api/health")):
        r = client.request(method, path, headers={"Host": host})
        assert r.status_code == 400, (method, path, r.text)
        assert "VMAST_ALLOWED_HOSTS" in r.json()["detail"]
    # nothing was stored through the refused names
    assert client.get("/api/vehicles").json() == []


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.1:8000", "localhost", "LOCALHOST:9",
                                  "[::1]:8000", "::1"])
def test_loopback_hosts_pass(client, host):
    assert client.get("/api/health", headers={"Host": host}).status_code == 200


def test_allowed_hosts_extend_and_star_opens(make_client, monkeypatch):
    monkeypatch.setenv("VMAST_ALLOWED_HOSTS", "vmast.lab.local, shaker-01")
    c = make_client()
    assert c.get("/api/health", headers={"Host": "vmast.lab.local:8000"}).status_code == 200
    assert c.get("/api/health", headers={"Host": "shaker-01"}).status_code == 200
    assert c.get("/api/health", headers={"Host": "other.lab.local"}).status_code == 400
    monkeypatch.setenv("VMAST_ALLOWED_HOSTS", "*")
    assert make_client().get("/api/health", headers={"Host": "any.name"}).status_code == 200


def test_bound_address_is_allowed(make_client):
    c = make_client(host="192.168.7.9", api_token="t")
    h = {"Authorization": "Bearer t"}
    assert c.get("/api/health", headers={**h, "Host": "192.168.7.9:8000"}).status_code == 200
    assert c.get("/api/health", headers={**h, "Host": "192.168.7.10"}).status_code == 400


CROSS = [
    {"Origin": "http://evil.example", "Sec-Fetch-Site": "cross-site"},
    {"Origin": "http://127.0.0.1:9999", "Sec-Fetch-Site": "same-site"},  # another local port
    {"Origin": "http://evil.example"},  # a browser without Sec-Fetch-*
    {"Origin": "null"},  # sandboxed frame / file:// page
    {"Sec-Fetch-Site": "cross-site"},  # no Origin at all
]


@pytest.mark.parametrize("headers", CROSS)
def test_cross_site_changes_are_refused(client, pf24, headers):
    vt = client.get(f"/api/vehicles/{pf24['vehicle_id']}").json()["toml"]
    r = client.post("/api/vehicles", content=vt,
                    headers={"Content-Type": "application/toml", **headers})
    assert r.status_code == 403, r.text
    assert "another site" in r.json()["detail"] or "is not this server" in r.json()["detail"]
    r = upload_event(client, sine_dac_files(n=64, n_channels=1), headers=headers)
    assert r.status_code == 403
    assert client.post("/api/jobs/1/cancel", headers=headers).status_code == 403
    assert client.delete("/api/events/1", headers=headers).status_code == 403
    assert client.put(f"/api/vehicles/{pf24['vehicle_id']}", content=vt,
                      headers={"Content-Type": "application/toml", **headers}).status_code == 403
    # nothing changed
    assert len(client.get("/api/vehicles").json()) == 1
    assert client.get("/api/events").json() == []
    # reads are not refused (the browser keeps a cross-site page from seeing the answer)
    assert client.get("/api/events", headers=headers).status_code == 200


@pytest.mark.parametrize("headers", [
    {"Origin": "http://127.0.0.1", "Sec-Fetch-Site": "same-origin"},
    {"Sec-Fetch-Site": "same-origin"},
    {"Sec-Fetch-Site": "none"},  # typed into the address bar / a bookmark
    {"Origin": "http://127.0.0.1"},
    {},  # curl, Python: no browser headers
])
def test_same_origin_and_programs_pass(client, headers):
    r = upload_event(client, sine_dac_files(n=64, n_channels=1),
                     headers={**headers, "X-VMAST-Client": "dashboard"})
    assert r.status_code == 201, r.text


def test_same_origin_compares_ports(client):
    h = {"Host": "127.0.0.1:8000"}
    ok = upload_event(client, sine_dac_files(n=64, n_channels=1),
                      headers={**h, "Origin": "http://127.0.0.1:8000"})
    assert ok.status_code == 201
    bad = upload_event(client, sine_dac_files(n=64, n_channels=1),
                       headers={**h, "Origin": "http://127.0.0.1:8001"})
    assert bad.status_code == 403


def test_configured_cors_origin_may_change(make_client):
    c = make_client(cors_origins=["http://dash.local:9000"])
    r = upload_event(c, sine_dac_files(n=64, n_channels=1),
                     headers={"Origin": "http://dash.local:9000", "Sec-Fetch-Site": "cross-site"})
    assert r.status_code == 201
    r = upload_event(c, sine_dac_files(n=64, n_channels=1),
                     headers={"Origin": "http://dash.local:9001", "Sec-Fetch-Site": "cross-site"})
    assert r.status_code == 403


def test_token_does_not_replace_the_origin_check(make_client):
    c = make_client(api_token="tok")
    h = {"Authorization": "Bearer tok", "Origin": "http://evil.example"}
    assert upload_event(c, sine_dac_files(n=64, n_channels=1), headers=h).status_code == 403


def test_host_of():
    from backend.security import host_of

    assert host_of("[::1]:8000") == "::1"
    assert host_of("Example.COM.:80") == "example.com"
    assert host_of("http://user@h.example:9/x") == "h.example"
    assert host_of("::1") == "::1"
