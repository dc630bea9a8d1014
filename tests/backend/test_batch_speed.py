"""The batch speed work (issue 16) keeps behaviour: the pyramid's vectorised upper levels
equal the per-group loop they replace, compact JSON holds the same values, and the warm-ups
touch no job and store nothing."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from backend.store import chunked


def _levels_loop(lev):
    """The pyramid's upper levels as the per-group loop computed them before."""
    levels = [lev]
    while len(lev.mn) > chunked.FANOUT:
        m = len(lev.mn)
        idx = np.arange(0, m, chunked.FANOUT)
        jmn = np.array([i + int(np.argmin(lev.mn[i:i + chunked.FANOUT])) for i in idx],
                       dtype=np.int64)
        jmx = np.array([i + int(np.argmax(lev.mx[i:i + chunked.FANOUT])) for i in idx],
                       dtype=np.int64)
        lev = chunked._Level(lev.block * chunked.FANOUT, lev.mn[jmn], lev.mx[jmx],
                             lev.imn[jmn], lev.imx[jmx], np.add.reduceat(lev.ss, idx))
        levels.append(lev)
    return levels


@pytest.mark.parametrize("n", [129, 1000, 1024, 9000, 102_401])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("case", ["plain", "nan", "inf", "ties"])
def test_pyramid_levels_equal_the_group_loop(n, dtype, case):
    y = np.random.default_rng(n).standard_normal(n).astype(dtype)
    if case == "nan":
        y[n // 3] = np.nan
    elif case == "inf":
        y[-200:] = np.inf
        y[:150] = -np.inf
    elif case == "ties":
        y[::3] = y[0]
    base = chunked._level0(y, 0, n)
    want = _levels_loop(base)
    got = chunked._levels_from(base)
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert g.block == w.block
        for f in ("mn", "mx", "imn", "imx", "ss"):
            a, b = getattr(g, f), getattr(w, f)
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), f


def test_json_bytes_compact_same_values():
    from backend.storage import json_bytes, jsonable

    doc = {"a": [1.0, float("nan"), 2, float("inf"), -0.0], "b": [True, 1, 2.5],
           "c": (1.0, 2.0), "d": {1: np.float64(3.5), "e": [np.int64(4), None]},
           "m": np.arange(6.0).reshape(2, 3)}
    raw = json_bytes(doc)
    assert b"\n" not in raw and b": " not in raw
    back = json.loads(raw)
    assert back == {"a": [1.0, None, 2, None, -0.0], "b": [True, 1, 2.5], "c": [1.0, 2.0],
                    "d": {"1": 3.5, "e": [4, None]}, "m": [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]}
    assert math.copysign(1.0, back["a"][4]) == -1.0
    assert jsonable([1, True]) == [1, True] and type(jsonable([1, True])[1]) is bool


def test_warm_ups_touch_no_job_and_store_nothing(tmp_path):
    import plotly
    from fastapi.testclient import TestClient
    from sqlalchemy import func, select

    from backend import dispatch
    from backend.app import create_app
    from backend.db import create_all, session_factory
    from backend.models import Job, Result
    from backend.queue import broker_transport_options
    from backend.settings import get_settings
    from backend.warmup import warm_api, warm_worker

    settings = get_settings(data_dir=tmp_path / "data")
    settings.ensure_dirs()
    create_all(settings)
    dispatch.reset_apps()
    assert warm_api() >= 0.0
    assert dispatch._apps == {}          # no settings: no queue app
    app = create_app(settings)
    assert app.state.plotly_gz == []
    assert warm_api(settings, app) >= 0.0
    # the pages' plotly.min.js is compressed once, at the warm-up, and served as it is
    assert len(app.state.plotly_gz) == 1
    with TestClient(app, base_url="http://127.0.0.1") as c:
        page = c.get("/").text
        url = page.split('src="/static/vendor/plotly-', 1)[1].split('"', 1)[0]
        r = c.get(f"/static/vendor/plotly-{url}", headers={"Accept-Encoding": "gzip"})
    assert r.status_code == 200 and r.headers["content-encoding"] == "gzip"
    assert int(r.headers["content-length"]) == len(app.state.plotly_gz[0])
    assert r.content == (Path(plotly.__file__).parent / "package_data"
                         / "plotly.min.js").read_bytes()
    # the publishing app is built (the first job submission takes it as it is) ...
    assert list(dispatch._apps) == [dispatch._key(settings)]
    assert dispatch.celery_app(settings) is next(iter(dispatch._apps.values()))
    assert warm_worker(settings) >= 0.0
    with session_factory(settings)() as s:
        assert s.scalar(select(func.count()).select_from(Job)) == 0
        assert s.scalar(select(func.count()).select_from(Result)) == 0
    stored = [p for folder in ("results", "events") if (settings.data_dir / folder).exists()
              for p in (settings.data_dir / folder).rglob("*") if p.is_file()]
    assert stored == []
    # ... and published nothing
    inbox = Path(broker_transport_options(settings)["data_folder_in"])
    assert not inbox.exists() or list(inbox.iterdir()) == []
    dispatch.reset_apps()


def test_keep_heap_is_best_effort():
    from worker import keep_heap

    assert keep_heap(0) in (True, False)  # no reserve: only the thresholds
