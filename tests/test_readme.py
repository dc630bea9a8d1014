"""The README's command-line flow runs as written: every file it names is one a previous
command wrote (``vmast serve`` / ``vmast worker`` are long-running and only parsed)."""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[list[str]]:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## Command line\s+```bash\n(.*?)```", text, re.S)
    assert block, "README.md has no '## Command line' bash block"
    cmds = []
    for line in block.group(1).splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            cmds.append(shlex.split(line))
    return cmds


def test_readme_command_line_flow_runs_as_written(tmp_path):
    cmds = readme_commands()
    assert all(c[0] == "vmast" for c in cmds)
    assert [c[1] for c in cmds][:3] == ["demo", "info", "map"]
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    for cmd in cmds:
        if cmd[1] in ("serve", "worker"):
            r = subprocess.run([sys.executable, "-m", "vmast.cli", cmd[1], "--help"],
                               capture_output=True, text=True, cwd=tmp_path, timeout=60)
            assert r.returncode == 0, r.stderr
            continue
        # every path the command reads exists before it runs (written by an earlier one)
        for arg in cmd[2:]:
            if "/" in arg and not arg.startswith("-") and not arg.endswith("/"):
                assert (tmp_path / arg).exists() or cmd[cmd.index(arg) - 1] == "--out", \
                    f"{' '.join(cmd)}: {arg} does not exist"
        r = subprocess.run([sys.executable, "-m", "vmast.cli", *cmd[1:]], capture_output=True,
                           text=True, cwd=tmp_path, timeout=600)
        assert r.returncode == 0, f"{' '.join(cmd)} failed:\n{r.stdout[-2000:]}\n{r.stderr}"
    assert (tmp_path / "out" / "synthetic_drive.rsp").is_file()
    assert (tmp_path / "out" / "synthetic_loads.rsp").is_file()
