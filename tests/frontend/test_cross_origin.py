"""The closed default in a real browser (issue 15).

A page served by a *second* local server (another port = another origin) is opened in
headless Chromium and tries what an attacker's page would: cancel a job, upload an event,
create a setup through a form, delete an event. The service must refuse every one and
nothing may change. A DNS-rebinding name (Chromium's host-resolver rule maps
``rebind.test`` to 127.0.0.1) gets 400 for the page and the API. The dashboard itself
(same origin) still changes data.
"""

from __future__ import annotations

import base64
import http.server
import json
import threading
import time
import urllib.request

import pytest

from tests.frontend.conftest import CHROMIUM, CHROMIUM_ARGS, Service, free_port
from tests.frontend.test_dashboard import wait_js


def _call(svc: Service, method: str, path: str, body: bytes | None = None,
          ctype: str = "application/json") -> tuple[int, object]:
    req = urllib.request.Request(svc.url + path, data=body, method=method)
    if body is not None:
        req.add_header("Content-Type", ctype)
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            raw = r.read()
            return r.status, (json.loads(raw) if raw else None)
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"null")


def _multipart(files: list[tuple[str, bytes]]) -> tuple[bytes, str]:
    b = "----vmastboundary"
    out = b""
    for fn, data in files:
        out += (f"--{b}\r\nContent-Disposition: form-data; name=\"files\"; filename=\"{fn}\"\r\n"
                "Content-Type: application/octet-stream\r\n\r\n").encode() + data + b"\r\n"
    return out + f"--{b}--\r\n".encode(), f"multipart/form-data; boundary={b}"


@pytest.fixture(scope="module")
def quiet_service(tmp_path_factory):
    """``vmast serve`` without workers: a job stays queued (cancellable) for the test."""
    svc = Service(tmp_path_factory.mktemp("vmast-xorigin") / "data", workers=0)
    try:
        svc.wait_ready(90)
        yield svc
    finally:
        svc.stop()


@pytest.fixture(scope="module")
def state(quiet_service):
    """An event, the PF 2.4 vehicle and powertrain and one queued job, made by a program."""
    from tests.backend.factories import pf24_texts, synthetic_dac_files

    svc = quiet_service
    body, ctype = _multipart(synthetic_dac_files(name="victim", duration_s=6.0))
    st, ev = _call(svc, "POST", "/api/events", body, ctype)
    assert st == 201, ev
    vt, pt = pf24_texts()
    st, v = _call(svc, "POST", "/api/vehicles", vt.encode(), "application/toml")
    assert st == 201, v
    st, p = _call(svc, "POST", "/api/powertrains", pt.encode(), "application/toml")
    assert st == 201, p
    st, batch = _call(svc, "POST", "/api/jobs", json.dumps({
        "kind": "full", "event_ids": [ev["id"]], "vehicle_id": v["id"],
        "powertrain_ids": [p["id"]]}).encode())
    assert st == 202, batch
    return {"event_id": ev["id"], "vehicle_id": v["id"], "vehicle_toml": vt,
            "job_id": batch["jobs"][0]["id"]}


ATTACK = """<!doctype html><html><body>
<iframe name="sink"></iframe>
<form id="f" method="POST" enctype="text/plain" target="sink" action="{target}/api/vehicles">
<input type="hidden" name="{field}" value="{value}"></form>
<script>
window.results = {{}};
async function attempt(name, fn) {{
  try {{ const r = await fn(); window.results[name] = r.type + ":" + r.status; }}
  catch (e) {{ window.results[name] = "blocked:" + e.name; }}
}}
(async () => {{
  const T = "{target}";
  await attempt("cancel", () => fetch(T + "/api/jobs/{job_id}/cancel",
                                      {{method: "POST", mode: "no-cors"}}));
  const bytes = Uint8Array.from(atob("{dac_b64}"), (c) => c.charCodeAt(0));
  const fd = new FormData();
  fd.append("files", new Blob([bytes]), "evil_1.dac");
  await attempt("upload", () => fetch(T + "/api/events", {{method: "POST", mode: "no-cors",
                                                          body: fd}}));
  await attempt("delete", () => fetch(T + "/api/events/{event_id}", {{method: "DELETE"}}));
  await attempt("cancel_cors", () => fetch(T + "/api/jobs/{job_id}/cancel",
      {{method: "POST", headers: {{"X-VMAST-Client": "dashboard"}}}}));
  document.getElementById("f").submit();
  window.results.form = "submitted";
  window.done = true;
}})();
</script></body></html>"""


def _serve_attack_page(html: str) -> tuple[http.server.ThreadingHTTPServer, str]:
    class H(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 - http.server's name
            data = html.encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def log_message(self, *a):
            pass

    port = free_port()
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", port), H)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv, f"http://127.0.0.1:{port}"


def test_cross_origin_page_cannot_change_anything(chromium, quiet_service, state, tmp_path):
    from tests.backend.factories import sine_dac_files

    svc = quiet_service
    events_before = svc.get("/api/events")
    vehicles_before = svc.get("/api/vehicles")
    dac = sine_dac_files(n=64, n_channels=1)[0][1]
    # the form body is "<field>=<value>" as text/plain: shaped like a TOML vehicle line
    html = ATTACK.format(target=svc.url, job_id=state["job_id"], event_id=state["event_id"],
                         dac_b64=base64.b64encode(dac).decode(), field='name = "evil"\n#',
                         value="x")
    srv, attacker = _serve_attack_page(html)
    try:
        ctx = chromium.new_context()
        page = ctx.new_page()
        seen: list[tuple[str, str, int]] = []
        page.on("response", lambda r: seen.append((r.request.method, r.url, r.status))
                if r.url.startswith(svc.url) else None)
        page.goto(attacker + "/")
        wait_js(page, "window.done === true", 20.0, "the cross-origin page to finish")
        page.wait_for_timeout(1500)  # the form's navigation of the iframe
        results = page.evaluate("window.results")
        ctx.close()
    finally:
        srv.shutdown()
    # what reached the service was refused with 403 (no-cors: the page sees only "opaque")
    posts = [(m, u, st) for m, u, st in seen if m == "POST"]
    assert posts, f"no POST reached the service: {seen} {results}"
    assert all(st == 403 for _, _, st in posts), posts
    assert {u.split(svc.url)[1] for _, u, _ in posts} >= {
        f"/api/jobs/{state['job_id']}/cancel", "/api/events", "/api/vehicles"}, posts
    # DELETE and a custom header need a CORS preflight, which the closed CORS refuses
    assert results["delete"].startswith("blocked"), results
    assert results["cancel_cors"].startswith("blocked"), results
    assert not any(m == "DELETE" for m, _, _ in seen), seen
    # nothing changed
    st, job = _call(svc, "GET", f"/api/jobs/{state['job_id']}")
    assert job["status"] == "queued", job
    assert svc.get("/api/events") == events_before
    assert svc.get("/api/vehicles") == vehicles_before


def test_dns_rebinding_name_gets_400(chromium, quiet_service, state):
    svc = quiet_service
    args = [*CHROMIUM_ARGS, "--host-resolver-rules=MAP rebind.test 127.0.0.1"]
    # a second browser (same Playwright) whose resolver sends rebind.test to 127.0.0.1
    browser = chromium.browser_type.launch(executable_path=CHROMIUM, args=args,
                                           headless=True)
    try:
        page = browser.new_page()
        url = f"http://rebind.test:{svc.port}"
        r = page.goto(url + "/")
        assert r is not None and r.status == 400, r and r.status
        assert "not a name of this server" in page.content()
        # the "attacker's" page on rebind.test is same-origin with rebind.test: it may
        # send anything, and every answer is 400
        out = page.evaluate("""async (id) => {
            const a = await fetch('/api/events');
            const b = await fetch('/api/jobs/' + id + '/cancel', {method: 'POST'});
            const c = await fetch('/api/events/1', {method: 'DELETE'});
            return [a.status, b.status, c.status, await a.text()];
        }""", state["job_id"])
        assert out[:3] == [400, 400, 400], out
        assert "victim" not in out[3]
    finally:
        browser.close()
    st, job = _call(svc, "GET", f"/api/jobs/{state['job_id']}")
    assert job["status"] == "queued"
    assert any(e["id"] == state["event_id"] for e in svc.get("/api/events"))


def test_same_origin_dashboard_still_changes_data(chromium, quiet_service, state):
    svc = quiet_service
    ctx = chromium.new_context()
    page = ctx.new_page()
    page.goto(svc.url + "/")
    wait_js(page, "!!(window.vmast && window.vmast.ready)", 30.0, "the dashboard")
    # the dashboard's own api() helper (with its X-VMAST-Client header), same origin
    out = page.evaluate("""async (id) => {
        const m = await import('/static/js/api.js');
        const j = await m.api('/api/jobs/' + id + '/cancel', {method: 'POST'});
        return j.status;
    }""", state["job_id"])
    ctx.close()
    assert out == "cancelled"
    st, job = _call(svc, "GET", f"/api/jobs/{state['job_id']}")
    assert job["status"] == "cancelled"



def test_markup_in_an_event_name_is_text_in_plot_titles(chromium, quiet_service):
    """An event named with an ``<a href>`` shows the characters in the Plotly title; no
    link (Plotly renders a subset of HTML in plot text)."""
    from tests.backend.factories import sine_dac_files

    svc = quiet_service
    evil = '<a href="https://evil.example/x">click</a><b>B</b>'
    files = sine_dac_files(name="html", n_channels=1, n=512)
    b = "----vmastboundary"
    body, ctype = _multipart(files)
    body = body.replace(f"--{b}--\r\n".encode(),
                        (f"--{b}\r\nContent-Disposition: form-data; name=\"name\"\r\n\r\n"
                         f"{evil}\r\n--{b}--\r\n").encode())
    st, ev = _call(svc, "POST", "/api/events", body, ctype)
    assert st == 201 and ev["name"] == evil, ev
    ctx = chromium.new_context(viewport={"width": 1280, "height": 800})
    page = ctx.new_page()
    page.goto(svc.url + "/")
    wait_js(page, "!!(window.vmast && window.vmast.ready)", 30.0, "the dashboard")
    page.select_option("#ql-event", str(ev["id"]))
    deadline = time.monotonic() + 20
    while not page.evaluate("""() => { const t = document.querySelector('#ql-plot .gtitle');
            return document.getElementById('ql-plot').dataset.rendered === 'true' && !!t
                && t.textContent.includes('click'); }"""):
        assert time.monotonic() < deadline, "the quick-look plot of the event did not render"
        time.sleep(0.1)
    title = page.evaluate("document.querySelector('#ql-plot .gtitle').textContent")
    links = page.evaluate("Array.from(document.querySelectorAll('#ql-plot a')).map(a => "
                          "a.getAttribute('href') || a.getAttribute('xlink:href'))")
    bold = page.evaluate("document.querySelectorAll('#ql-plot .gtitle [style*=\"bold\"]').length")
    ctx.close()
    assert evil in title, title
    assert not any("evil.example" in (h or "") for h in links), links
    assert bold == 0
