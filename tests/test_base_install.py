"""The default install (no extras) runs the embedded service: nothing on its path may need a
package that only the ``scale`` or ``test`` extras install.

The test environment has every extra, so a missing import would not show anywhere else: a
fresh clone's ``dev.py serve`` once started an API whose workers all crashed at start-up,
because the broker transports imported kombu's Redis transport, which needs ``redis``. Here a
subprocess hides those packages (``sys.modules[name] = None`` makes their import fail) and
builds what ``vmast serve`` builds on the embedded defaults: the app, the worker's Celery app
and its broker connection, then sends and receives a message through the filesystem broker.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: installed by the `scale` / `test` extras only
EXTRAS_ONLY = ("redis", "psycopg", "psycopg_binary", "boto3", "botocore", "moto",
               "playwright", "hypothesis", "rpc3_file", "httpx")

SCRIPT = """
import sys
for name in {hidden!r}:
    sys.modules[name] = None
from pathlib import Path
from backend.settings import Settings
settings = Settings(data_dir=Path({data!r}))
from backend.app import create_app
create_app(settings)
from worker.celery_app import make_celery
app = make_celery(settings)
with app.connection_for_write() as conn:
    print(type(conn.transport).__module__, type(conn.transport).__name__)
    q = conn.SimpleQueue("vmast-base-install-check")
    q.put({{"ok": 1}})
    msg = q.get(timeout=10)
    print("message", msg.payload)
    msg.ack()
    q.close()
import vmast.cli  # the console script's module
print("OK")
"""


def test_embedded_service_needs_no_extra(tmp_path):
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(SCRIPT.format(
        hidden=EXTRAS_ONLY, data=str(tmp_path / "data")))], cwd=ROOT, env=env,
        capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    out = r.stdout.splitlines()
    assert out[0] == "backend.broker_transports FilesystemTransport", out
    assert "message {'ok': 1}" in out and out[-1] == "OK", out
