"""The numerical core does not depend on the service: vmast/ imports nothing of the web,
the database, the queue or the backend/worker packages (house style, "Layers")."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {"fastapi", "starlette", "uvicorn", "sqlalchemy", "celery", "kombu", "redis",
             "psycopg", "pydantic_settings", "backend", "worker"}
# the CLI may start the service, but only by importing it lazily inside the command
LAZY_OK = {"vmast/cli/serve.py", "vmast/cli/worker.py"}


def _imports(tree: ast.AST, *, top_level_only: bool) -> list[tuple[int, str]]:
    found = []
    nodes = tree.body if top_level_only else list(ast.walk(tree))  # type: ignore[attr-defined]
    for node in nodes:
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module.split(".")[0]))
    return found


def test_core_sources_import_no_service_modules():
    bad = []
    for path in sorted((ROOT / "vmast").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for lineno, mod in _imports(tree, top_level_only=rel in LAZY_OK):
            if mod in FORBIDDEN:
                bad.append(f"{rel}:{lineno} imports {mod}")
    assert not bad, "the core must not import service modules:\n" + "\n".join(bad)


def test_importing_the_core_loads_no_service_modules():
    code = (
        "import importlib, pkgutil, sys, vmast\n"
        "for m in pkgutil.walk_packages(vmast.__path__, 'vmast.'):\n"
        "    if m.name not in ('vmast.cli.serve', 'vmast.cli.worker', 'vmast.__main__', 'vmast.cli.__main__'):\n"
        "        importlib.import_module(m.name)\n"
        f"bad = sorted(k for k in sys.modules if k.split('.')[0] in {sorted(FORBIDDEN)!r})\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         check=True, timeout=300)
    assert out.stdout.strip() == "", f"service modules loaded by the core: {out.stdout}"


def test_backend_never_imports_the_worker_package():
    """core <- backend <- worker: the queue contract lives in backend/queue.py, which both
    sides import, so the service floor never imports the worker floor (not even lazily)."""
    bad = []
    for path in sorted((ROOT / "backend").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for lineno, mod in _imports(tree, top_level_only=False):
            if mod == "worker":
                bad.append(f"{rel}:{lineno} imports worker")
    assert not bad, "backend must not import the worker package:\n" + "\n".join(bad)


def test_worker_tasks_do_not_start_the_reaper():
    """The task module handles messages; whoever runs a worker starts the reaper beside it."""
    tree = ast.parse((ROOT / "worker" / "tasks.py").read_text(encoding="utf-8"))
    mods = [m for _, m in _imports(tree, top_level_only=False)]
    names = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert "backend.reaper" not in names, mods
