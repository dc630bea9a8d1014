"""The dashboard in real headless Chromium against the real service (``vmast serve``).

One engineer's session, end to end: upload a synthetic event through the drop zone, store the
PF 2.4 vehicle and powertrain from their TOML files, make a new version of the design (front
mounts 20 % stiffer in z) with "save as new version", queue the batch of two designs, watch the
progress bars, open the results and the comparison (the two versions paired on the event). Every expected plot must have rendered with traces,
axes and data; no console error may occur and no request may leave 127.0.0.1. Screenshots and a
PDF print of each page go to ``test-artifacts/``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import EXAMPLES
from tests.frontend.helpers import PageWatch, set_all_checked

pytestmark = pytest.mark.browser

EVENT_S = 30.0
FS_HZ = 512.0

#: plot id -> minimum number of traces on the results page of a ``full`` job
JOB_PLOTS = {
    "plot-correlation": 27,       # 3×3 panels × measured / rigid / reproduced
    "plot-euler-chassis": 3,
    "plot-euler-powertrain": 3,
    "plot-flex": 9,
    "plot-relative": 3,
    "plot-drive": 9,
    "plot-mount-acc": 9,
    "plot-deflections": 9,
    "plot-loads": 9,
    "plot-rainflow": 1,
    "plot-fatigue": 1,
}


def wait_js(page, expr: str, timeout: float = 60.0, what: str = ""):
    """Poll a JS expression from Python (the page's CSP forbids Playwright's eval-based waits)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        v = page.evaluate(expr)
        if v:
            return v
        time.sleep(0.1)
    notes = page.evaluate("Array.from(document.querySelectorAll('.status:not([hidden]), .error'))"
                          ".map(n => (n.id || n.className) + ': ' + n.textContent).join(' | ')")
    raise AssertionError(f"timed out after {timeout} s waiting for {what or expr}; "
                         f"the page says: {notes}")


def plot_facts(page, plot_id: str) -> dict:
    """What Plotly drew: traces, their point counts, axes in the DOM."""
    return page.evaluate("""(id) => {
        const d = document.getElementById(id);
        if (!d || !d.data) return null;
        const fl = d._fullLayout || {};
        return {
          traces: d.data.length,
          points: d.data.map(t => (t.y || []).length),
          finite: d.data.every(t => (t.y || []).every(v => v === null || Number.isFinite(v))),
          axes: Object.keys(fl).filter(k => /^[xy]axis\\d*$/.test(k)).length,
          xticks: d.querySelectorAll('.xtick').length,
          yticks: d.querySelectorAll('.ytick').length,
          traceNodes: d.querySelectorAll('.trace, .scatterlayer .trace, .barlayer .trace').length,
          yType: fl.yaxis ? fl.yaxis.type : null,
          xRange: fl.xaxis ? fl.xaxis.range : null,
        };
    }""", plot_id)


def assert_plot(page, plot_id: str, min_traces: int) -> dict:
    f = plot_facts(page, plot_id)
    assert f is not None, f"{plot_id} was not drawn"
    assert f["traces"] >= min_traces, f"{plot_id}: {f['traces']} traces, expected ≥ {min_traces}"
    assert all(n > 0 for n in f["points"]), f"{plot_id}: empty trace(s) {f['points']}"
    assert f["finite"], f"{plot_id}: non-finite data"
    assert f["axes"] >= 2 and f["xticks"] > 0 and f["yticks"] > 0, f"{plot_id}: axes missing {f}"
    assert f["traceNodes"] >= 1, f"{plot_id}: no trace in the SVG/canvas layers"
    return f


def screenshot(page, artifacts, name: str) -> None:
    page.screenshot(path=str(artifacts / f"{name}.png"), full_page=True)


@pytest.fixture(scope="module")
def event_files(tmp_path_factory):
    from tests.backend.factories import synthetic_dac_files

    folder = tmp_path_factory.mktemp("event")
    paths = []
    # nine accelerometer channels [g] and one measured mount load [N] (channel 10)
    t = np.arange(int(EVENT_S * FS_HZ)) / FS_HZ
    load = 950.0 + 400.0 * np.sin(2 * np.pi * 3.0 * t) + 150.0 * np.sin(2 * np.pi * 11.0 * t)
    for name, data in synthetic_dac_files(name="lap_cpg010", duration_s=EVENT_S, fs_hz=FS_HZ,
                                          extra={"10": load}):
        p = folder / name
        p.write_bytes(data)
        paths.append(str(p))
    return sorted(paths)


@pytest.fixture(scope="module")
def session(chromium, service, event_files, tmp_path_factory):
    """The whole page session, run once; the tests below check its parts."""
    ctx = chromium.new_context(viewport={"width": 1280, "height": 800})
    page = ctx.new_page()
    out: dict = {"page": page, "watches": {}}
    yield out
    ctx.close()


def test_upload_setups_batch_results_compare(session, service, event_files, artifacts):
    page = session["page"]
    base = service.url

    # ---------------------------------------------------------------- start page
    watch = PageWatch(page, base)
    page.goto(base + "/")
    wait_js(page, "window.vmast && window.vmast.ready", 30, "the start page")

    # upload through the drop zone's file input
    page.set_input_files("#file-input", event_files)
    assert "10 files" in page.text_content("#upload-files")
    page.click("#upload-btn")
    page.wait_for_selector("#upload-status[data-kind=ok]", timeout=30_000)
    assert "10 channels" in page.text_content("#upload-status")
    ups = page.evaluate("window.vmast.uploadProgress")
    assert ups and ups[-1] == 1, f"upload progress never reached 100 %: {ups}"
    rows = page.query_selector_all("#events-table tbody tr[data-event-id]")
    assert len(rows) == 1
    assert "512" in rows[0].inner_text() and "30" in rows[0].inner_text()
    # quick look at a channel, drawn from an envelope sized to the plot
    wait_js(page, "document.getElementById('ql-plot').dataset.rendered === 'true'", 20,
            "the quick look")
    ql = assert_plot(page, "ql-plot", 1)
    assert ql["points"][0] <= 4000 < EVENT_S * FS_HZ, "the quick look should be an envelope"

    # setups: the vehicle and the powertrain from their TOML files
    page.set_input_files("#setup-file", str(EXAMPLES / "pf24" / "vehicle.toml"))
    page.click("#setup-save")
    page.wait_for_selector("#setup-status[data-kind=ok]", timeout=10_000)
    assert "vehicle #" in page.text_content("#setup-status")
    page.click("#setups [data-kind=powertrains]")
    page.set_input_files("#setup-file", str(EXAMPLES / "pf24" / "powertrain.toml"))
    page.click("#setup-save")
    wait_js(page, "document.querySelector('#setup-status').dataset.kind === 'ok'", 10)
    base_pt = page.text_content("#setup-status")
    assert "powertrain #" in base_pt
    # the form shows the stored powertrain: front mounts A and B, 2000 N/mm in z
    kz = page.input_value('#setup-form input[data-key="mounts.A.stiffness_n_per_mm[2]"]')
    assert float(kz) == pytest.approx(2000.0)

    # design variant: front mounts (A, B) 20 % stiffer in z, saved as a new version
    page.uncheck('#variant-mounts input[value="C"]')
    page.uncheck('#variant-axes input[value="x"]')
    page.uncheck('#variant-axes input[value="y"]')
    page.fill("#variant-factor", "1.2")
    page.click("#variant-apply")
    assert float(page.input_value(
        '#setup-form input[data-key="mounts.A.stiffness_n_per_mm[2]"]')) == pytest.approx(2400.0)
    assert float(page.input_value(
        '#setup-form input[data-key="mounts.A.stiffness_n_per_mm[0]"]')) == pytest.approx(2000.0)
    assert float(page.input_value(
        '#setup-form input[data-key="mounts.C.stiffness_n_per_mm[2]"]')) == pytest.approx(2000.0)
    # the edit is made in the TOML text: numbers changed, the file's comments kept
    assert "stiffness_n_per_mm = [2000.0, 2000.0, 2400.0]" in page.input_value("#setup-toml")
    assert "# about the centre of mass" in page.input_value("#setup-toml")
    page.click("#setup-save")
    wait_js(page, "document.querySelector('#setup-status').textContent !== "
            f"{base_pt!r} && document.querySelector('#setup-status').dataset.kind === 'ok'", 10,
            "the new version to be saved")
    pts = service.get("/api/powertrains")
    assert len(pts) == 2
    variant = pts[1]
    assert variant["parent_id"] == pts[0]["id"] and variant["version"] == 2
    assert variant["data"]["mounts"]["A"]["stiffness_n_per_mm"] == [2000.0, 2000.0, 2400.0]
    assert variant["data"]["mounts"]["B"]["stiffness_n_per_mm"] == [2000.0, 2000.0, 2400.0]
    assert variant["data"]["mounts"]["C"]["stiffness_n_per_mm"] == [2000.0, 2000.0, 2000.0]

    # processing parameters from a preset, offered in the run selector with the presets
    page.click("#setups [data-kind=params]")
    page.click("#preset-tools button[data-preset=thesis]")
    wait_js(page, "document.querySelector('#setup-status').textContent.includes('parameters #')",
            10, "the preset to be stored")
    assert page.input_value('#setup-form input[data-key="preset"]') == "thesis"
    opts = page.eval_on_selector_all("#run-params input", "os => os.map(o => o.value)")
    assert opts[0] == "" and "preset:thesis" in opts and "preset:accurate" in opts
    assert any(o.isdigit() for o in opts)
    # the default preset only for the batch (ticking more makes one batch per parameter set)
    assert page.eval_on_selector_all("#run-params input:checked", "os => os.map(o => o.value)") \
        == [""]

    # run: the event × both designs
    page.check("#run-events input")
    set_all_checked(page, "#run-powertrains input")
    assert "2 jobs" in page.text_content("#run-count")
    page.check('#run-params input[value="preset:thesis"]')
    assert "4 jobs (1 event × 2 designs × 2 parameter sets)" in page.text_content("#run-count")
    page.uncheck('#run-params input[value="preset:thesis"]')
    assert "2 jobs" in page.text_content("#run-count")
    # fatigue settings and the measured load for simulation vs test
    page.click("#run-options summary")
    page.fill("#opt-k", "6")
    page.fill("#opt-measured", "F_A_z=10")
    page.click("#run-btn")
    page.wait_for_selector("#run-status[data-kind=ok]", timeout=10_000)
    wait_js(page, "document.querySelectorAll('#jobs-table tr[data-job-id]').length === 2", 10)
    wait_js(page, "Array.from(document.querySelectorAll('#jobs-table tr[data-job-id]'))"
            ".every(r => ['succeeded', 'failed'].includes(r.dataset.status))", 180,
            "both jobs to finish")
    statuses = page.eval_on_selector_all("#jobs-table tr[data-job-id]",
                                         "rs => rs.map(r => r.dataset.status)")
    assert statuses == ["succeeded", "succeeded"], page.inner_text("#jobs-table")
    job_ids = sorted(page.eval_on_selector_all("#jobs-table tr[data-job-id]",
                                               "rs => rs.map(r => r.dataset.jobId)"), key=int)
    # the progress bars moved: each went from below 100 % to 100 %, and the bars showed
    # intermediate progress while the jobs ran
    seen = page.evaluate("window.vmast.progress")
    states = page.evaluate("window.vmast.statuses")
    for jid in job_ids:
        assert seen[jid][0] < 1.0 and seen[jid][-1] == 1.0, f"job {jid} progress {seen[jid]}"
        assert states[jid][0] in ("queued", "running") and states[jid][-1] == "succeeded", states
    # and the bars showed the jobs under way (a fraction between 0 and 1, or "running")
    # whenever a job ran long enough for the progress stream to see it: it polls the job
    # table every sse_poll_s, and a 30 s event's job can now be over in less
    from backend.settings import Settings

    poll_s = Settings.model_fields["sse_poll_s"].default
    runs = [service.get(f"/api/jobs/{jid}") for jid in job_ids]
    longest = max(float(j.get("elapsed_s") or 0.0) for j in runs)
    if longest >= 4 * poll_s:
        assert any(0.0 < p < 1.0 for jid in job_ids for p in seen[jid]) or \
            any("running" in states[jid] for jid in job_ids), \
            f"no progress seen in jobs of up to {longest:.2f} s: {seen} {states}"
    bars = page.eval_on_selector_all("#jobs-table .progress",
                                     "bs => bs.map(b => [b.dataset.value, b.textContent])")
    assert all(v == "100.0" for v, _ in bars), bars
    screenshot(page, artifacts, "index")
    watch.assert_clean()

    # ---------------------------------------------------------------- results of job 1
    job_page = session["page"].context.new_page()
    watch_job = PageWatch(job_page, base)
    job_page.goto(f"{base}/jobs/{job_ids[0]}")
    wait_js(job_page, "window.vmast && window.vmast.ready", 60, "the results page")
    assert job_page.eval_on_selector_all('.plot[data-rendered="error"]', "n => n.length") == 0, \
        job_page.inner_text("#sections")
    for plot_id, n in JOB_PLOTS.items():
        assert_plot(job_page, plot_id, n)
    # each plot drawn once: its margins already fit the labels, so automargin grew none of
    # them (a grown margin means Plotly drew the plot a second time)
    grown = job_page.evaluate("""Array.from(document.querySelectorAll('#sections .js-plotly-plot'))
        .map(d => [d.id, ['l', 'r', 't', 'b'].filter(k => Math.abs(d._fullLayout._size[k]
                                                               - d._fullLayout.margin[k]) > 0.5)])
        .filter(([, ks]) => ks.length)""")
    assert grown == [], f"automargin grew margins (a second draw): {grown}"
    # the correlation plot was drawn once, already on its 2 s window: its traces hold the
    # window's samples when the page is ready, and each group was read twice (the whole
    # record for the numbers and double-click, the window), not three times
    win = job_page.evaluate("document.getElementById('plot-correlation').dataset.window")
    assert win, "the correlation plot has no default window"
    lo, hi = (float(x) for x in win.split(","))
    assert hi - lo == pytest.approx(2.0, abs=1e-3)
    span = job_page.evaluate("""(() => { const xs = document.getElementById('plot-correlation')
        .data.flatMap(t => [t.x[0], t.x[t.x.length - 1]]); return [Math.min(...xs),
        Math.max(...xs)]; })()""")
    assert lo - 2 / FS_HZ <= span[0] and span[1] <= hi + 2 / FS_HZ, (span, win)
    corr_reads = [u for u in watch_job.requests if "/channels/accel_measured" in u]
    assert len(corr_reads) == 2 and sum("t_start=" in u for u in corr_reads) == 1, corr_reads
    # the job and its result came in one request (?include=result), read once
    job_reads = [u.split(f"/api/jobs/{job_ids[0]}", 1)[1] for u in watch_job.requests
                 if f"/api/jobs/{job_ids[0]}" in u and "/channels/" not in u]
    assert job_reads.count("?include=result") == 1 and "/result" not in job_reads, job_reads
    # the tables (built while plotly.min.js loads) are all there when the page is ready, and
    # the sections in reading order: the report first, the modes last
    assert job_page.eval_on_selector_all("#sections .fig-numbers table", "n => n.length") >= 8
    assert job_page.eval_on_selector_all("#drivefile-report table", "n => n.length") >= 1
    # the report's Check cells are table cells as tall as their rows (a block-level cell
    # from the checklists' `.check` rule drew its borders out of line with the row's)
    misfit = job_page.eval_on_selector_all("#drivefile-report td.check", """cs => cs
        .map(c => [c.textContent, getComputedStyle(c).display, c.getBoundingClientRect(),
                   c.parentElement.getBoundingClientRect()])
        .filter(([, d, b, r]) => d !== 'table-cell' || Math.abs(b.top - r.top) > 0.5
                                 || Math.abs(b.bottom - r.bottom) > 0.5)
        .map(([t, d]) => [t, d])""")
    n_checks = job_page.eval_on_selector_all("#drivefile-report td.check", "cs => cs.length")
    assert n_checks >= 5 and misfit == [], misfit
    order = job_page.eval_on_selector_all("#sections > section", "s => s.map(x => x.id)")
    assert order[0] == "drivefile-report" and order[1] == "correlation" and \
        order[-1] == "modes", order
    # double-click (autorange): the whole record again, from the series kept
    job_page.evaluate("Plotly.relayout('plot-correlation', {'xaxis.autorange': true})")
    wait_js(job_page, "document.getElementById('plot-correlation').dataset.zoomed === 'false'",
            20, "the whole record in the correlation plot")
    span = job_page.evaluate("""(() => { const xs = document.getElementById('plot-correlation')
        .data.flatMap(t => [t.x[0], t.x[t.x.length - 1]]); return [Math.min(...xs),
        Math.max(...xs)]; })()""")
    assert span[0] < 0.1 and span[1] > EVENT_S - 0.1, span
    # long traces come as envelopes sized to the plot, not as every sample
    drive = plot_facts(job_page, "plot-drive")
    assert max(drive["points"]) < EVENT_S * FS_HZ
    # numbers beside the pictures: max, min and RMS of every channel (exact, not of the envelope)
    for sec in ("drive", "flex", "euler", "mount-acc", "bushings"):
        cells = job_page.eval_on_selector_all(
            f"#{sec} .fig-numbers tbody td.num", "ts => ts.map(t => t.textContent)")
        assert cells and all(c not in ("", "–") for c in cells), (sec, cells)
    # the fatigue bars are on a log axis, with the numbers beside them
    assert plot_facts(job_page, "plot-fatigue")["yType"] == "log"
    fat_rows = job_page.eval_on_selector_all("#fatigue-table tbody tr",
                                             "rs => rs.map(r => r.innerText)")
    assert len(fat_rows) == 9 and all("F_" in r for r in fat_rows), fat_rows
    assert "k = 6" in job_page.text_content("#fatigue")
    # simulation vs test: the measured load on channel 10 against F_A_z
    st = job_page.eval_on_selector_all("#simtest-table tbody tr",
                                       "rs => rs.map(r => r.innerText)")
    assert len(st) == 1 and st[0].startswith("F_A_z\t10\t"), st
    assert_plot(job_page, "plot-simtest-0", 4)   # PSD and exceedance, simulated and measured
    # each correlation panel carries its fit numbers
    ann = job_page.evaluate("document.getElementById('plot-correlation')._fullLayout"
                            ".annotations.map(a => a.text)")
    assert len(ann) == 9 and all(" r " in a and "resid" in a for a in ann), ann
    # the modal table and the downloads
    assert len(job_page.query_selector_all("#modes table tbody tr")) == 6
    links = job_page.eval_on_selector_all("#downloads a.dl", "as => as.map(a => a.dataset.format)")
    assert {"rsp", "mat", "csv", "dac"} <= set(links)
    with job_page.expect_download() as dl:
        job_page.click('#downloads a.dl[data-what="drive"][data-format="csv"]')
    assert dl.value.suggested_filename.endswith(".csv")
    # every download link answers with a non-empty file
    hrefs = job_page.eval_on_selector_all("#downloads a.dl", "as => as.map(a => a.href)")
    assert len(hrefs) == 12
    for href in hrefs:
        r = job_page.request.get(href)
        assert r.ok and len(r.body()) > 100, (href, r.status)

    # zoom: the window is re-fetched at full resolution, and the linked plot follows
    job_page.evaluate("Plotly.relayout('plot-loads', {'xaxis.range': [10.0, 11.0]})")
    wait_js(job_page, "document.getElementById('plot-loads').dataset.zoomed === 'true' && "
            "document.getElementById('plot-deflections').dataset.zoomed === 'true'", 20,
            "the zoomed re-fetch")
    zoomed = job_page.evaluate("""(() => { const d = document.getElementById('plot-loads').data[0];
        return {n: d.x.length, x0: d.x[0], x1: d.x[d.x.length - 1],
                step: d.x[1] - d.x[0]}; })()""")
    assert zoomed["n"] >= FS_HZ * 1.0, f"zoom did not fetch every sample: {zoomed}"
    assert zoomed["step"] == pytest.approx(1.0 / FS_HZ, rel=1e-6)
    assert 9.9 <= zoomed["x0"] <= 10.01 and 10.99 <= zoomed["x1"] <= 11.1
    drange = plot_facts(job_page, "plot-deflections")["xRange"]
    assert drange == pytest.approx([10.0, 11.0], abs=1e-6)
    job_page.evaluate("Plotly.relayout('plot-loads', {'xaxis.autorange': true})")
    wait_js(job_page, "document.getElementById('plot-loads').dataset.zoomed === 'false'", 20)

    # the rainflow matrix view
    job_page.select_option("#rainflow-mode", "matrix")
    wait_js(job_page, "document.getElementById('plot-rainflow').data[0].type === 'heatmap'", 20)
    screenshot(job_page, artifacts, "job")
    job_page.emulate_media(media="print")
    assert job_page.evaluate("getComputedStyle(document.querySelector('.topbar')).display") \
        == "none"
    pdf = job_page.pdf(path=str(artifacts / "job.pdf"), format="A4", landscape=True,
                       print_background=True)
    assert len(pdf) > 50_000
    job_page.emulate_media(media="screen")
    watch_job.assert_clean()

    # ---------------------------------------------------------------- comparison, from the page
    for jid in job_ids:
        page.check(f'#jobs-table input[value="{jid}"]')
    page.click("#compare-btn")
    page.wait_for_url(lambda u: u.endswith(f"/compare?job_ids={','.join(job_ids)}"))
    watch_cmp = PageWatch(page, base)  # new document: a fresh watch of its console
    wait_js(page, "window.vmast && window.vmast.ready && !document.getElementById('del').hidden",
            60, "the comparison page")
    # the two versions of the design, paired on the one event: DEL per channel for both
    dl = assert_plot(page, "plot-del", 2)
    assert dl["points"] == [9, 9]
    ev = assert_plot(page, "plot-event-0", 1)
    assert ev["traces"] == 1   # the variant against the baseline, not the baseline itself
    ratios = page.evaluate("document.getElementById('plot-event-0').data[0].y")
    assert len(ratios) == 9 and all(r is not None and r > 0 for r in ratios)
    # stiffer front mounts in z change the front z loads: their ratio is not 1
    xs = page.evaluate("document.getElementById('plot-event-0').data[0].x")
    assert abs(ratios[xs.index("F_A_z")] - 1.0) > 1e-3
    # another baseline: the variant; ratios invert
    pts_now = service.get("/api/powertrains")
    page.select_option("#baseline", str(pts_now[1]["id"]))
    wait_js(page, "window.vmast.ready && document.getElementById('plot-event-0').data[0].name"
            f".includes('(#{pts_now[0]['id']})')", 20, "the other baseline")
    inv = page.evaluate("document.getElementById('plot-event-0').data[0].y")
    assert inv[xs.index("F_A_z")] == pytest.approx(1.0 / ratios[xs.index("F_A_z")], rel=1e-9)
    assert page.is_visible("#simtest")
    assert_plot(page, "plot-simtest", 1)
    assert page.eval_on_selector_all("#simtest-table tbody tr", "rs => rs.length") == 2
    screenshot(page, artifacts, "compare")
    watch_cmp.assert_clean()
    watch.assert_clean()


def ensure_inputs(service, event_files) -> None:
    """An event, the vehicle and the powertrain in the service (through the API), if missing."""
    import httpx

    with httpx.Client(base_url=service.url, timeout=30) as c:
        if not c.get("/api/events").json():
            files = [("files", (Path(f).name, Path(f).read_bytes())) for f in event_files]
            c.post("/api/events", files=files).raise_for_status()
        for kind, name in (("vehicles", "vehicle.toml"), ("powertrains", "powertrain.toml")):
            if not c.get(f"/api/{kind}").json():
                c.post(f"/api/{kind}", content=(EXAMPLES / "pf24" / name).read_bytes(),
                       headers={"Content-Type": "application/toml"}).raise_for_status()


def test_refused_and_failed_jobs_say_why(session, service, event_files):
    """A refused batch and a job failing in the worker both explain themselves in words."""
    ensure_inputs(service, event_files)
    page = session["page"]
    watch = PageWatch(page, service.url)
    page.goto(service.url + "/")
    wait_js(page, "window.vmast && window.vmast.ready", 30)

    # refused when queued: shaking an event that is not a drive file (422 from the API)
    page.check("#run-events input")
    page.check("#run-powertrains input")
    page.select_option("#run-kind", "shake")
    page.click("#run-btn")
    page.wait_for_selector("#run-status[data-kind=error]", timeout=10_000)
    refused = page.text_content("#run-status")
    assert "Not queued" in refused and "not a drive file" in refused, refused

    # failing in the worker: a design whose mounts were scaled to zero stiffness
    page.click("#setups [data-kind=powertrains]")
    page.select_option("#setup-select", index=0)
    wait_js(page, "document.querySelectorAll('#variant-mounts input').length === 3", 10)
    page.fill("#variant-factor", "0")
    page.click("#variant-apply")
    page.fill("#setup-name", "no stiffness at all")
    page.click("#setup-save")
    wait_js(page, "document.querySelector('#setup-status').textContent.startsWith('Saved')", 10)
    page.select_option("#run-kind", "full")
    set_all_checked(page, "#run-powertrains input", checked=False)
    page.locator("#run-powertrains input").last.check()
    assert "1 job" in page.text_content("#run-count")
    page.click("#run-btn")
    page.wait_for_selector("#run-status[data-kind=ok]", timeout=10_000)
    row = wait_js(page, "(() => { const r = document.querySelector('#jobs-table tr.job-error');"
                  " return r && r.innerText; })()", 60, "the failed job")
    assert "failed" in row and "stiffness" in row, row
    jid = page.evaluate("document.querySelector('#jobs-table tr[data-status=failed]')"
                        ".dataset.jobId")
    page.goto(f"{service.url}/jobs/{jid}")
    wait_js(page, "window.vmast && window.vmast.ready", 30)
    assert "failed" in page.text_content("#job-status")
    assert "stiffness" in page.text_content("#job-status")
    # the only console error is the browser's own note of the refused (422) request
    watch.assert_clean(allow=["status of 422"])


def test_api_token_entered_once(chromium, tmp_path):
    """With VMAST_API_TOKEN set, the page asks for the token, keeps it for the tab and sends it."""
    from tests.frontend.conftest import Service

    token = "s3cret-token-for-the-dashboard-test"
    svc = Service(tmp_path / "data", workers=0, env={"VMAST_API_TOKEN": token})
    try:
        svc.wait_ready(60, token=token)
        ctx = chromium.new_context(viewport={"width": 1280, "height": 800})
        page = ctx.new_page()
        watch = PageWatch(page, svc.url)
        auth: list[str | None] = []
        page.on("request", lambda r: auth.append(r.headers.get("authorization"))
                if "/api/" in r.url else None)
        page.goto(svc.url + "/")
        wait_js(page, "window.vmast && window.vmast.ready", 30)
        wait_js(page, "document.getElementById('token-box').classList.contains('needed')", 10,
                "the token box to ask for the token")
        assert "needs an API token" in page.text_content("#token-state")
        page.fill("#token-input", token)
        page.click("#token-save")
        wait_js(page, "document.getElementById('events-status').textContent.startsWith('No events')",
                10, "the events to load with the token")
        assert page.evaluate("sessionStorage.getItem('vmast.apiToken')") == token
        assert f"Bearer {token}" in auth
        # the refused calls before the token was given are the only console errors
        watch.assert_clean(allow=["status of 401"])
        # a reload keeps the token: no 401 any more
        watch2 = PageWatch(page, svc.url)
        n_before = len(auth)
        page.reload()
        wait_js(page, "window.vmast && window.vmast.ready", 30)
        assert all(a == f"Bearer {token}" for a in auth[n_before:]) and len(auth) > n_before
        assert "no token" not in page.text_content("#token-state")
        watch2.assert_clean()
        ctx.close()
    finally:
        svc.stop()


def test_rpc3_drive_file_upload_and_shake_job(session, service, event_files, tmp_path, artifacts):
    """One RPC III file through the drop zone (a drive file A_x … C_z [mm]), bad uploads refused
    with the file named, and a shaking-only job whose results page draws what it has."""
    from tests.backend.factories import drive_rpc3_file

    ensure_inputs(service, event_files)
    page = session["page"]
    watch = PageWatch(page, service.url)
    page.goto(service.url + "/")
    wait_js(page, "window.vmast && window.vmast.ready", 30)

    name, data = drive_rpc3_file(name="drive_cpg010", n=4096)
    rsp = tmp_path / name
    rsp.write_bytes(data)
    # an RPC III file holds a whole event: mixed with DAC files it is refused before sending
    page.set_input_files("#file-input", [str(rsp), event_files[0]])
    assert page.is_disabled("#upload-btn")
    assert "RPC III file alone" in page.text_content("#upload-status")
    # a corrupt DAC file: the server refuses the upload and names the file
    bad = tmp_path / "broken_1.dac"
    bad.write_bytes(b"this is not a DAC file" * 10)
    page.set_input_files("#file-input", [str(bad)])
    page.click("#upload-btn")
    page.wait_for_selector("#upload-status[data-kind=error]", timeout=20_000)
    assert "broken_1.dac" in page.text_content("#upload-status")
    # the RPC III drive file alone
    n_events = len(service.get("/api/events"))
    page.set_input_files("#file-input", [str(rsp)])
    page.fill("#event-name", "drive cpg010")
    page.click("#upload-btn")
    page.wait_for_selector("#upload-status[data-kind=ok]", timeout=20_000)
    assert "9 channels" in page.text_content("#upload-status")
    events = service.get("/api/events")
    assert len(events) == n_events + 1 and events[-1]["name"] == "drive cpg010"
    assert [c["name"] for c in events[-1]["channels"]][:3] == ["A_x", "A_y", "A_z"]

    # shaking only, on that drive file
    ev_id = events[-1]["id"]
    set_all_checked(page, "#run-events input", checked=False)
    page.check(f'#run-events input[value="{ev_id}"]')
    set_all_checked(page, "#run-powertrains input", checked=False)
    page.locator("#run-powertrains input").first.check()
    page.select_option("#run-kind", "shake")
    page.click("#run-btn")
    page.wait_for_selector("#run-status[data-kind=ok]", timeout=10_000)
    jid = wait_js(page, "(() => { const r = Array.from(document.querySelectorAll("
                  "'#jobs-table tr[data-job-id]')).find(r => r.innerText.includes('drive cpg010'));"
                  " return r && r.dataset.status === 'succeeded' && r.dataset.jobId; })()", 90,
                  "the shaking job")
    page.goto(f"{service.url}/jobs/{jid}")
    wait_js(page, "window.vmast && window.vmast.ready", 60)
    for plot_id in ("plot-drive", "plot-euler-powertrain", "plot-mount-acc", "plot-deflections",
                    "plot-loads", "plot-rainflow", "plot-fatigue"):
        assert_plot(page, plot_id, 1)
    # no drive-file report, so no correlation or chassis figures
    assert page.query_selector("#plot-correlation") is None
    assert page.query_selector("#plot-euler-chassis") is None
    screenshot(page, artifacts, "job-shake")
    watch.assert_clean(allow=["status of 422"])
