"""The paired design comparison in real headless Chromium against the real service.

An engineer with 2 events × 2 designs: the soft design is made on the start page with the
variant tools and "Save as a new design"; the batch is queued from the run form with two
parameter choices that are the same parameters (queued once); on the compare page the batch is
picked from a list, a duty-cycle schedule is loaded from a TOML file and the baseline design
chosen. The page must show per-event ratios of the design against the baseline only, the
schedule DEL table with the service's numbers, shares adding to 100 %, no clipped axis title,
no table past its card, no colliding value labels and no console error — at 1280 and 1920 px.
"""

from __future__ import annotations

import time

import httpx
import pytest

from tests.conftest import EXAMPLES
from tests.frontend.helpers import PageWatch, set_all_checked
from tests.frontend.test_dashboard import assert_plot, wait_js

pytestmark = pytest.mark.browser

EVENTS = ("lap_cpg010", "lap_cpg03a")
SCHEDULE = '''\
name = "PG durability 150k km"
equivalent_cycles = 1.0e6        # N_eq of the damage-equivalent load

[[events]]
event = "lap_cpg010"             # event name
repeats = 1200.0

[[events]]
event = "lap_cpg03a"
repeats = 300.0
'''

#: layout facts of the page: axis titles inside their plots, tables inside their cards,
#: bar value labels apart from each other
LAYOUT_JS = """() => {
  const box = (n) => n.getBoundingClientRect();
  const out = {clipped: [], overflowing: [], collisions: [], labels: 0, plots: 0, tables: 0};
  for (const d of document.querySelectorAll('.card:not([hidden]) .js-plotly-plot')) {
    out.plots++;
    const p = box(d);
    for (const t of d.querySelectorAll('.g-xtitle text, .g-ytitle text, .gtitle')) {
      const b = box(t);
      if (!b.width) continue;
      if (b.left < p.left - 0.5 || b.right > p.right + 0.5 || b.top < p.top - 0.5 || b.bottom > p.bottom + 0.5)
        out.clipped.push(`${d.id}: ${t.textContent}`);
    }
    const texts = Array.from(d.querySelectorAll('.bartext')).map(box).filter((b) => b.width > 0);
    out.labels += texts.length;
    for (let i = 0; i < texts.length; i++) for (let j = i + 1; j < texts.length; j++) {
      const a = texts[i], b = texts[j];
      if (a.left < b.right - 0.5 && b.left < a.right - 0.5 && a.top < b.bottom - 0.5 && b.top < a.bottom - 0.5)
        out.collisions.push(`${d.id}: label ${i} and ${j}`);
    }
  }
  for (const t of document.querySelectorAll('.card:not([hidden]) table')) {
    out.tables++;
    const card = t.closest('.card');
    const wrap = t.closest('.table-wrap');
    const c = box(card);
    if (!wrap) { if (box(t).right > c.right + 0.5) out.overflowing.push(t.id || 'table'); continue; }
    const w = box(wrap);
    const scrolls = getComputedStyle(wrap).overflowX === 'auto';
    if (w.right > c.right + 0.5 || w.left < c.left - 0.5 || (!scrolls && wrap.scrollWidth > wrap.clientWidth))
      out.overflowing.push(t.id || 'table');
  }
  return out;
}"""


#: page loads wait this long [ms]: the machine is shared, plotly.min.js is 4.8 MB
NAV_TIMEOUT_MS = 120_000


def new_page(chromium, width: int = 1280, height: int = 900):
    ctx = chromium.new_context(viewport={"width": width, "height": height})
    ctx.set_default_navigation_timeout(NAV_TIMEOUT_MS)
    ctx.set_default_timeout(NAV_TIMEOUT_MS)
    return ctx, ctx.new_page()


def check_layout(page, what: str) -> dict:
    facts = page.evaluate(LAYOUT_JS)
    assert facts["plots"] >= 4, (what, facts)
    assert not facts["clipped"], f"{what}: clipped titles {facts['clipped']}"
    assert not facts["overflowing"], f"{what}: tables past their card {facts['overflowing']}"
    assert not facts["collisions"], f"{what}: colliding value labels {facts['collisions']}"
    return facts


@pytest.fixture(scope="module")
def inputs(service):
    """Two events, the vehicle and the basic powertrain, through the API."""
    from tests.backend.factories import synthetic_dac_files

    with httpx.Client(base_url=service.url, timeout=60) as c:
        for i, name in enumerate(EVENTS):
            files = [("files", (fn, b)) for fn, b in
                     synthetic_dac_files(name=name, duration_s=8.0, fs_hz=256.0, seed=i)]
            c.post("/api/events", files=files).raise_for_status()
        ids = {}
        for kind, fn in (("vehicles", "vehicle.toml"), ("powertrains", "powertrain.toml")):
            r = c.post(f"/api/{kind}", content=(EXAMPLES / "pf24" / fn).read_bytes(),
                       headers={"Content-Type": "application/toml"})
            r.raise_for_status()
            ids[kind] = r.json()["id"]
    return ids


def test_two_events_two_designs_paired(chromium, service, inputs, artifacts, tmp_path):
    base = service.url
    ctx, page = new_page(chromium)
    api = httpx.Client(base_url=base, timeout=30)

    # ------------------------------------------------ a design variant, saved as a new design
    watch = PageWatch(page, base)
    page.goto(base + "/")
    wait_js(page, "window.vmast && window.vmast.ready", 30, "the start page")
    page.click("#setups [data-kind=powertrains]")
    page.select_option("#setup-select", str(inputs["powertrains"]))
    wait_js(page, "document.querySelector('#setup-toml').value.includes('PF 2.4 basic')", 10)
    page.select_option("#variant-what", "stiffness")
    for ax in ("x", "y"):
        page.uncheck(f'#variant-axes input[value="{ax}"]')
    page.fill("#variant-factor", "0.6")
    page.click("#variant-apply")
    toml = page.input_value("#setup-toml")
    assert "stiffness_n_per_mm = [2000.0, 2000.0, 1200.0]" in toml
    assert "# about the centre of mass" in toml          # the file's comments stay
    page.fill("#setup-name", "PF 2.4 soft z")
    page.click("#setup-save-design")
    wait_js(page, "document.querySelector('#setup-status').dataset.kind === 'ok'", 10,
            "the new design to be saved")
    assert "a new design derived from" in page.text_content("#setup-status")
    soft = api.get("/api/powertrains").json()[-1]
    assert soft["name"] == "PF 2.4 soft z" and soft["version"] == 1
    assert soft["derived_from_id"] == inputs["powertrains"] and soft["root_id"] == soft["id"]
    assert soft["toml"].startswith("# PF 2.4 L powertrain")
    assert soft["data"]["mounts"]["C"]["stiffness_n_per_mm"] == [2000.0, 2000.0, 1200.0]

    # ------------------------------------------------ the batch: 2 events × 2 designs, once
    set_all_checked(page, "#run-events input")
    set_all_checked(page, "#run-powertrains input")
    page.check('#run-params input[value="preset:accurate"]')   # = the default preset
    count = page.text_content("#run-count")
    assert count.startswith("4 jobs (2 events × 2 designs × 1 parameter set)"), count
    assert "the same parameters, run once" in count
    page.click("#run-btn")
    page.wait_for_selector("#run-status[data-kind=ok]", timeout=10_000)
    assert "queued once" in page.text_content("#run-status")
    wait_js(page, "document.querySelectorAll('#jobs-table tr[data-job-id]').length === 4", 10)
    wait_js(page, "Array.from(document.querySelectorAll('#jobs-table tr[data-job-id]'))"
            ".every(r => ['succeeded', 'failed'].includes(r.dataset.status))", 240,
            "the four jobs to finish")
    jobs = api.get("/api/jobs").json()
    assert [j["status"] for j in jobs] == ["succeeded"] * 4, [j["error"] for j in jobs]
    batch_id = jobs[0]["batch_id"]
    assert {j["batch_id"] for j in jobs} == {batch_id}
    heads = page.eval_on_selector_all("#jobs-table thead th", "ts => ts.map(t => t.textContent)")
    for h in ("Batch", "Vehicle", "Powertrain design", "Parameter set"):
        assert h in heads, heads
    row = page.eval_on_selector_all("#jobs-table tr[data-job-id] td",
                                    "ts => ts.map(t => t.textContent)")
    assert "accurate preset (default)" in row and str(batch_id) in row
    assert any("PF 2.4 soft z" in c for c in row) and any("PF 2.4 FWD" in c for c in row)
    watch.assert_clean()

    # ------------------------------------------------ the compare page: batch, schedule, baseline
    page.goto(base + "/compare")
    watch = PageWatch(page, base)
    wait_js(page, "window.vmast && window.vmast.ready", 30, "the compare page")
    page.select_option("#batch", str(batch_id))
    wait_js(page, "window.vmast.ready && !document.getElementById('del').hidden", 60)
    sched_file = tmp_path / "pg.toml"
    sched_file.write_text(SCHEDULE, encoding="utf-8")
    page.set_input_files("#schedule-file", str(sched_file))
    wait_js(page, "window.vmast.ready && document.querySelector('#settings').textContent"
            ".includes('PG durability 150k km')", 60, "the schedule to be applied")
    page.select_option("#baseline", str(inputs["powertrains"]))
    wait_js(page, "window.vmast.ready && new URLSearchParams(location.search).get('baseline_design')"
            f" === '{inputs['powertrains']}'", 60, "the baseline")
    q = dict(p.split("=") for p in page.url.split("?", 1)[1].split("&"))
    assert q["batch_id"] == str(batch_id) and q["schedule_id"].isdigit()
    cmp = api.get("/api/compare", params={**q, "paired": "true"}).json()
    (g,) = cmp["groups"]
    basic_id, soft_id = inputs["powertrains"], soft["id"]
    assert g["baseline_powertrain_id"] == basic_id

    # per event: only the design against the baseline, on that event, with the service's ratios
    n_events = page.eval_on_selector_all("#event-plots .js-plotly-plot", "ds => ds.length")
    assert n_events == 2
    for i in range(2):
        f = assert_plot(page, f"plot-event-{i}", 1)
        assert f["traces"] == 1
        d = page.evaluate(f"(() => {{ const d = document.getElementById('plot-event-{i}');"
                          "return {name: d.data[0].name, x: d.data[0].x, y: d.data[0].y,"
                          " event: d.closest('figure').dataset.event}; })()")
        assert d["name"].startswith("PF 2.4 soft z")
        pe = next(p for p in g["per_event"] if p["event"] == d["event"]
                  and p["powertrain_id"] == soft_id)
        assert d["y"] == pytest.approx([pe["channels"][c]["ratio_del"] for c in d["x"]],
                                       rel=1e-12)
        # softer z mounts carry smaller vertical loads: the ratio is not 1
        assert abs(d["y"][d["x"].index("F_C_z")] - 1.0) > 1e-3

    # the schedule DEL table: the service's DEL per design and channel
    rows = {r["powertrain_id"]: r["channels"] for r in g["schedule"]}
    cells = page.eval_on_selector_all("#del-table tbody tr", """rs => rs.map(r => [r.dataset.channel,
        Array.from(r.querySelectorAll('td[data-del]')).map(t => Number(t.dataset.del))])""")
    assert len(cells) == 9
    for ch, dels in cells:
        assert dels == [rows[basic_id][ch]["del"], rows[soft_id][ch]["del"]]
    assert_plot(page, "plot-del", 2)
    # shares add to 100 % in the table and in the stacked bars
    totals = page.eval_on_selector_all("#shares-table td[data-total]",
                                       "ts => ts.map(t => t.textContent)")
    assert len(totals) == 18 and set(totals) == {"100.0"}
    stacks = page.evaluate("Array.from(document.querySelectorAll('#share-plots .js-plotly-plot'))"
                           ".map(p => p.data[0].y.map((_, i) => p.data.reduce((s, t) => s + t.y[i], 0)))")
    assert len(stacks) == 2   # one stacked-bar plot per design
    for stack in stacks:
        assert stack == pytest.approx([100.0] * 9, rel=1e-9)
    for r in g["schedule"]:
        for ch in r["channels"].values():
            assert sum(ch["shares"].values()) == pytest.approx(100.0, rel=1e-12)

    # layout at 1280 px and at 1920 px; screenshots of both
    facts = check_layout(page, "1280 px")
    assert facts["labels"] >= 9, facts
    page.screenshot(path=str(artifacts / "compare-paired-1280.png"), full_page=True)
    page.set_viewport_size({"width": 1920, "height": 1000})
    time.sleep(1.0)   # Plotly's responsive relayout
    check_layout(page, "1920 px")
    page.screenshot(path=str(artifacts / "compare-paired-1920.png"), full_page=True)
    watch.assert_clean()

    # ------------------------------------------------ the job page: DEL beside pseudo-damage
    page.set_viewport_size({"width": 1280, "height": 900})
    jid = jobs[0]["id"]
    page.goto(f"{base}/jobs/{jid}")
    watch = PageWatch(page, base)
    wait_js(page, "window.vmast && window.vmast.ready", 60, "the job page")
    head = page.eval_on_selector_all("#fatigue-table thead th", "ts => ts.map(t => t.textContent)")
    assert "DEL [N] (N_eq 1.00e+6)" in head, head
    fat = api.get(f"/api/jobs/{jid}/result").json()["fatigue"]
    k, ref = fat["settings"]["k"], fat["settings"]["ref"]
    for r in fat["table"]:
        assert r["del"] == pytest.approx(ref * (r["pseudo_damage"] / 1e6) ** (1 / k), rel=1e-12)
    assert "N_eq = 1.00e+6" in page.text_content("#fatigue")
    watch.assert_clean()
    api.close()
    ctx.close()


def test_old_page_address_with_job_ids(chromium, service, inputs):
    """``/compare?job_ids=…`` (the start page's "Compare selected") shows the paired view."""
    with httpx.Client(base_url=service.url, timeout=30) as c:
        jobs = [j for j in c.get("/api/jobs").json() if j["status"] == "succeeded"]
    if len(jobs) < 2:
        pytest.skip("needs the jobs of test_two_events_two_designs_paired")
    ctx, page = new_page(chromium)
    watch = PageWatch(page, service.url)
    ids = ",".join(str(j["id"]) for j in jobs)
    page.goto(f"{service.url}/compare?job_ids={ids}")
    wait_js(page, "window.vmast && window.vmast.ready && !document.getElementById('del').hidden",
            60, "the comparison of picked jobs")
    assert page.eval_on_selector_all("#job-list input:checked", "bs => bs.length") == len(jobs)
    assert "each event once" in page.text_content("#settings")
    check_layout(page, "job_ids")
    watch.assert_clean()
    ctx.close()


def test_a_schedule_naming_an_unknown_event_is_refused_in_words(chromium, service, inputs,
                                                                 tmp_path):
    with httpx.Client(base_url=service.url, timeout=30) as c:
        batches = sorted({j["batch_id"] for j in c.get("/api/jobs").json()
                          if j["status"] == "succeeded"})
    if not batches:
        pytest.skip("needs the jobs of test_two_events_two_designs_paired")
    ctx, page = new_page(chromium)
    watch = PageWatch(page, service.url)
    page.goto(f"{service.url}/compare?batch_id={batches[0]}")
    wait_js(page, "window.vmast && window.vmast.ready && !document.getElementById('del').hidden",
            60, "the comparison")
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "wrong lap"\n[[events]]\nevent = "lap_nowhere"\nrepeats = 10\n',
                   encoding="utf-8")
    page.set_input_files("#schedule-file", str(bad))
    page.wait_for_selector("#compare-status[data-kind=error]", timeout=30_000)
    msg = page.text_content("#compare-status")
    assert "events[0].event = 'lap_nowhere'" in msg and "lap_cpg010" in msg, msg
    # a schedule that is not valid at all is refused when stored, naming the key and value
    worse = tmp_path / "worse.toml"
    worse.write_text('name = "x"\n[[events]]\nevent = "lap_cpg010"\nrepeats = -1\n',
                     encoding="utf-8")
    page.set_input_files("#schedule-file", str(worse))
    wait_js(page, "document.querySelector('#compare-status').textContent.includes('worse.toml')",
            30, "the refusal")
    assert "events[0].repeats = -1" in page.text_content("#compare-status")
    # the only console errors are the browser's notes of the refused (422) requests
    watch.assert_clean(allow=["status of 422"])
    ctx.close()
