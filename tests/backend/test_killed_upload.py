"""The API process killed (SIGKILL) in the middle of storing an upload: what it had written is
an orphan that no row names, and the reaper removes it after the grace period (issue 15: "Killing
the API mid-upload left a 200 MB orphan file").

A real uvicorn process on SQLite takes a ~200 MB DAC upload; the test watches the data
directory and kills the process as soon as the event's container starts to appear (its
temporary file, or the file itself before the row is committed). Then, with the API gone, the
reaper's orphan scan (grace period over) must leave exactly the files rows refer to.
"""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

from tests.backend.factories import sine_dac_files
from tests.backend.test_upload_memory import _write_dac_event, start_api


def _stored(data: Path) -> set[str]:
    return {str(p.relative_to(data)) for folder in ("events", "results")
            for p in (data / folder).rglob("*") if p.is_file()}


def test_api_killed_while_storing_an_upload_leaves_no_orphan_after_the_reaper(tmp_path):
    import httpx

    from backend.db import dispose_engines, session_scope
    from backend.models import Event
    from backend.services.housekeeping import remove_orphans
    from backend.settings import Settings

    data, spool = tmp_path / "data", tmp_path / "spool"
    spool.mkdir()
    paths = _write_dac_event(tmp_path / "up", n_channels=9, n=5_830_000)  # 9 × 23.3 MB
    hit = False
    for _attempt in range(3):
        proc, url = start_api(data, spool)
        try:
            r = httpx.post(f"{url}/api/events",
                           files=[("files", f) for f in sine_dac_files(n=256)])
            assert r.status_code == 201, r.text
            before = _stored(data)
            handles = [open(p, "rb") for p in paths]  # noqa: SIM115 - closed below
            err: list[BaseException] = []

            def upload(handles=handles, url=url, err=err) -> None:
                try:
                    httpx.post(f"{url}/api/events", timeout=600,
                               files=[("files", (p.name, h, "application/octet-stream"))
                                      for p, h in zip(paths, handles, strict=True)])
                except BaseException as e:  # noqa: BLE001 - the server is killed under it
                    err.append(e)

            t = threading.Thread(target=upload, daemon=True)
            t.start()
            deadline = time.monotonic() + 300
            while t.is_alive() and time.monotonic() < deadline:
                if _stored(data) - before:      # the container is being written
                    proc.send_signal(signal.SIGKILL)
                    break
                time.sleep(0.002)
            proc.wait(timeout=30)
            t.join(timeout=60)
            for h in handles:
                h.close()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=30)
        settings = Settings(data_dir=data, orphan_grace_s=1e-6)
        try:
            with session_scope(settings) as s:
                n_events = s.query(Event).count()
                left = _stored(data) - before
                if n_events == 1 and left:
                    hit = True                  # killed between writing and committing
                    removed = remove_orphans(settings, s)
                    assert sorted(removed) == sorted(left)
                    assert _stored(data) == before    # what the committed event uses
                    break
        finally:
            dispose_engines()
        # the upload was committed before the kill (or nothing written yet): start again
        import shutil

        shutil.rmtree(data)
    assert hit, "the kill never landed between the container's write and the commit"
    # the spooled upload (an unnamed temporary file) went with the process
    assert not any(p.is_file() for p in spool.rglob("*"))
