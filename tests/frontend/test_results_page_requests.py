"""What the results page asks the server for while its plots load (issue 16, cold load): the
job with its result, then the plots' group reads in binary — nothing else until every plot
has its data; the facts box has the inputs' names from the job row at once, the parameter
set's name and the disk use come after."""

from __future__ import annotations

import re

import pytest

from tests.frontend.helpers import PageWatch
from tests.frontend.test_dashboard import wait_js
from tests.frontend.test_housekeeping_ui import _prepare

pytestmark = pytest.mark.browser


def test_only_the_job_and_binary_plot_reads_before_the_plots_are_in(chromium, service):
    base = service.url
    got = _prepare(base)
    c, ev, jid = got["client"], got["event"], got["job"]
    job = c.get(f"/api/jobs/{jid}").json()
    ctx = chromium.new_context(viewport={"width": 1280, "height": 900})
    page = ctx.new_page()
    watch = PageWatch(page, base)
    page.goto(f"{base}/jobs/{jid}")
    wait_js(page, "window.vmast && window.vmast.ready", 120, "the job page")
    reqs = page.evaluate("""() => performance.getEntriesByType('resource')
        .filter((e) => e.name.includes('/api/') && e.startTime < window.vmast.readyAt)
        .map((e) => e.name.replace(location.origin, ''))""")
    assert reqs[0] == f"/api/jobs/{jid}?include=result"
    reads = reqs[1:]
    assert reads and all(re.match(rf"^/api/jobs/{jid}/channels/\w+\?names=.*&format=binary$", r)
                         for r in reads), reqs
    assert page.evaluate("Object.keys(window.vmast.plots).length") >= 3
    assert page.locator('.plot[data-rendered="true"]').count() >= 3
    assert page.locator('.plot[data-rendered="error"]').count() == 0
    # the facts box: the names from the job row, before anything else was asked for
    facts = page.inner_text("#job-facts")
    assert f"{ev['name']} (#{ev['id']})" in facts and f"{job['vehicle_name']} (#" in facts
    # then the disk use (asked for once the plots were in)
    wait_js(page, "window.vmast && window.vmast.factsReady", 60, "the facts box")
    page.wait_for_selector("#job-storage [data-bytes]", timeout=30_000)
    usage = page.evaluate("""() => performance.getEntriesByType('resource')
        .filter((e) => e.name.endsWith('/usage')).map((e) => e.startTime)""")
    assert usage and min(usage) >= page.evaluate("window.vmast.readyAt")
    watch.assert_clean()
    ctx.close()
