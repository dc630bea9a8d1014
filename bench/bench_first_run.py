"""A new user's first ten minutes: fresh clone → ``python3 dev.py serve`` → the demo result.

Clones this repository's committed HEAD into a temporary folder, empties the kernel cache
(``XDG_CACHE_HOME`` pointed at an empty folder, ``NUMBA_CACHE_DIR`` unset: a machine that
never ran VMAST) and runs ``python3 dev.py serve --port P --data-dir D`` exactly as the
README says (virtual environment, install, solver warm-up, ``vmast serve --demo``). Prints
when the page first answers and when the demo job has its result, from the start of the
command. Target (issue 14): the demo result ≤ 10 s after the page answers.

    python3 bench/bench_first_run.py [--keep]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

from bench_dashboard import free_port, stop_session

ROOT = Path(__file__).resolve().parents[1]


def get(url: str):
    with urllib.request.urlopen(url, timeout=10) as r:
        body = r.read()
    return json.loads(body) if body[:1] in (b"{", b"[") else body


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", action="store_true", help="keep the clone (prints its path)")
    ap.add_argument("--timeout", type=float, default=1800.0)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="vmast-first-run-"))
    clone = tmp / "vmast"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
    head = subprocess.run(["git", "-C", str(clone), "log", "--oneline", "-1"], check=True,
                          capture_output=True, text=True).stdout.strip()
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("VMAST_", "NUMBA_", "VIRTUAL_ENV"))}
    env["XDG_CACHE_HOME"] = str(tmp / "empty-cache")
    print(f"fresh clone of {head} in {clone}; empty kernel cache; load average "
          f"{os.getloadavg()[0]:.2f}", flush=True)
    t0 = time.monotonic()
    lines: list[tuple[float, str]] = []
    proc = subprocess.Popen([sys.executable, "dev.py", "serve", "--port", str(port),
                             "--data-dir", str(tmp / "data")], cwd=clone, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)

    def pump() -> None:
        for line in proc.stdout:
            lines.append((time.monotonic() - t0, line.rstrip()))
    threading.Thread(target=pump, daemon=True).start()
    t_page = t_demo = None
    try:
        while time.monotonic() - t0 < args.timeout:
            if proc.poll() is not None:
                raise SystemExit("dev.py serve exited:\n" + "\n".join(s for _, s in lines[-30:]))
            try:
                if t_page is None:
                    get(base + "/")
                    t_page = time.monotonic() - t0
                jobs = get(base + "/api/jobs")
                if any(j["status"] == "succeeded" for j in jobs):
                    t_demo = time.monotonic() - t0
                    break
                bad = [j for j in jobs if j["status"] in ("failed", "cancelled")]
                if bad:
                    raise SystemExit(f"the demo job {bad[0]['status']}: {bad[0].get('error')}")
            except OSError:
                pass
            time.sleep(0.1)
    finally:
        stop_session(proc, 60.0)
    for t, s in lines:
        if s.startswith("[dev]") or "solver" in s or "demo" in s.lower():
            print(f"  {t:7.1f} s  {s}")
    if t_page is None or t_demo is None:
        raise SystemExit("the page or the demo result did not come within the timeout")
    print(f"page answers at {t_page:.1f} s; demo result at {t_demo:.1f} s: "
          f"{t_demo - t_page:.1f} s after the page answers (target ≤ 10 s: "
          f"{'met' if t_demo - t_page <= 10 else 'MISSED'}); load average "
          f"{os.getloadavg()[0]:.2f}")
    if args.keep:
        print(f"clone kept in {clone}")
    else:
        import shutil
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
