#!/usr/bin/env python3
"""One-step setup and run for a fresh machine with Python >= 3.11 (standard library only).

    python3 dev.py serve [vmast serve options]   # set up .venv, start VMAST with a demo event
    python3 dev.py test  [pytest options]        # set up .venv with test tools, run the tests

The virtual environment lives in ``.venv`` beside this file and is (re)installed only when
``pyproject.toml`` changed since the last install; both then compile the shaking kernels
ahead of time when a kernel source changed (``vmast aot --if-missing``). ``test`` also installs Debian's Chromium
(browser tests) and docker-compose (compose-file validation) system-wide when they are
missing and it runs as root with apt-get, and says so before it does; elsewhere the tests
that need them skip with a message.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
PY = BIN / ("python.exe" if os.name == "nt" else "python")


def say(msg: str) -> None:
    print(f"[dev] {msg}", flush=True)


def run(cmd: list[str], **kw) -> None:
    subprocess.run(cmd, check=True, **kw)


def ensure_venv(extras: str) -> None:
    if sys.version_info < (3, 11):  # noqa: UP036 - dev.py runs on whatever python3 is
        sys.exit(f"VMAST needs Python >= 3.11, this is {sys.version.split()[0]}")
    if not PY.exists():
        say(f"creating virtual environment in {VENV}")
        venv.EnvBuilder(with_pip=True).create(VENV)
    stamp = VENV / f".installed-{extras or 'base'}"
    digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    if stamp.exists() and stamp.read_text() == digest:
        return
    say(f"installing vmast{'[' + extras + ']' if extras else ''} and its dependencies")
    run([str(PY), "-m", "pip", "install", "--quiet", "--upgrade", "pip"])
    target = f".[{extras}]" if extras else "."
    run([str(PY), "-m", "pip", "install", "--quiet", "-e", target], cwd=ROOT)
    stamp.write_text(digest)


def ensure_aot() -> None:
    """The shaking kernels compiled ahead of time for this source version and machine
    (``vmast aot``; a minute when a kernel changed, nothing otherwise). Where that fails (no
    C compiler) the kernels are compiled at their first use, as before."""
    subprocess.call([str(BIN / "vmast"), "aot", "--if-missing"], cwd=ROOT)


def apt_install(binary: str, package: str, *extra: str) -> None:
    if shutil.which(binary) or Path(f"/usr/bin/{binary}").exists():
        return
    if os.name != "posix" or os.geteuid() != 0 or not shutil.which("apt-get"):
        say(f"{binary} not found and cannot be installed here (needs root and apt-get): "
            "the tests that need it will be skipped")
        return
    say(f"installing Debian package {package}")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    marker = Path("/var/lib/apt/lists/partial")
    if not any(Path("/var/lib/apt/lists").glob("*Packages*")) or not marker.exists():
        run(["apt-get", "update", "-q"], env=env)
    try:
        run(["apt-get", "install", "-y", "-q", *extra, package], env=env)
    except subprocess.CalledProcessError:
        run(["apt-get", "update", "-q"], env=env)
        run(["apt-get", "install", "-y", "-q", *extra, package], env=env)


def cmd_serve(args: list[str]) -> int:
    ensure_venv("")
    ensure_aot()
    say("warming up the solver (vmast warmup: compiled on the first run only, then cached)")
    subprocess.call([str(BIN / "vmast"), "warmup"], cwd=ROOT)
    argv = [str(BIN / "vmast"), "serve", *args]
    if "--demo" not in args and "--no-demo" not in args:
        argv.append("--demo")
    argv = [a for a in argv if a != "--no-demo"]
    say("starting: " + " ".join(argv[1:]))
    return subprocess.call(argv, cwd=ROOT)


def system_packages_needed() -> list[tuple[str, str, tuple[str, ...]]]:
    """(binary, Debian package, apt options) that `test` would install system-wide."""
    want = [("chromium", "chromium", ()),
            ("docker-compose", "docker-compose", ("--no-install-recommends",))]
    return [w for w in want if not (shutil.which(w[0]) or Path(f"/usr/bin/{w[0]}").exists())]


def cmd_test(args: list[str]) -> int:
    ensure_venv("test")
    ensure_aot()
    missing = system_packages_needed()
    if missing:
        say("the browser tests need Chromium and the compose check needs docker-compose; "
            "missing here: " + ", ".join(m[0] for m in missing))
        if os.name == "posix" and os.geteuid() == 0 and shutil.which("apt-get"):
            say("installing system-wide with apt-get (outside .venv): Debian package(s) "
                + ", ".join(m[1] for m in missing))
    for binary, package, extra in missing:
        apt_install(binary, package, *extra)
    return subprocess.call([str(PY), "-m", "pytest", *args], cwd=ROOT)


def main() -> int:
    if len(sys.argv) < 2 or sys.argv[1] not in {"serve", "test"}:
        print(__doc__)
        return 2
    what, rest = sys.argv[1], sys.argv[2:]
    return cmd_serve(rest) if what == "serve" else cmd_test(rest)


if __name__ == "__main__":
    sys.exit(main())
