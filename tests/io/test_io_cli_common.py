"""CLI behaviour shared by every command: progress bars only on a terminal, one-line
errors with a non-zero exit, plain tables."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from vmast.cli import build_parser, main
from vmast.cli._common import format_table, progress_bar
from vmast.io import ChannelSet, write_timeseries


def test_progress_bar_is_quiet_when_not_a_terminal(capsys):
    assert not sys.stderr.isatty()
    with progress_bar("work") as progress:
        for i in range(5):
            progress(i / 4, f"step {i}")
    assert capsys.readouterr().err == ""


def test_progress_bar_draws_on_a_terminal(capsys):
    with progress_bar("work", enabled=True) as progress:
        progress(0.5, "half way")
        progress(0.25, "going back is ignored")
        progress(2.0, "clipped to 100 %")
    err = capsys.readouterr().err
    assert "work:" in err and "50%" in err and "100%" in err and "half way" in err


def _event(tmp_path):
    t = np.arange(2048) / 256
    cs = ChannelSet.from_array(np.c_[np.sin(2 * np.pi * 3 * t), 2 * np.sin(2 * np.pi * 5 * t)],
                               ["F_A_z", "F_B_z"], ["N", "N"], 1 / 256)
    write_timeseries(tmp_path / "sim.csv", cs)
    return tmp_path / "sim.csv"


def test_fatigue_shows_a_bar_on_a_terminal_only(tmp_path, capsys, monkeypatch):
    f = _event(tmp_path)
    assert main(["fatigue", str(f), "--vs", str(f)]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == ""
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert main(["fatigue", str(f), "--vs", str(f)]) == 0
    tty = capsys.readouterr()
    assert "fatigue:" in tty.err and "100%" in tty.err
    assert tty.out == quiet.out  # the bar goes to stderr and leaves the tables alone


def _commands():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return set(sub.choices)


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["info", "{bad}"], "bad.dac"),
        (["fatigue", "{bad}"], "bad.dac"),
        (["fatigue", "{csv}", "--vs", "{bad}"], "bad.dac"),
        (["modes", "{toml}"], "bad.toml"),
        (["shake", "--powertrain", "{toml}", "--out", "{out}", "{csv}"], "bad.toml"),
        (["drivefile", "--vehicle", "{toml}", "--out", "{out}", "{csv}"], "bad.toml"),
    ],
)
def test_every_command_reports_errors_in_one_line(tmp_path, capsys, argv, named):
    if argv[0] not in _commands():
        pytest.skip(f"command {argv[0]!r} is not built into this version")
    (tmp_path / "bad.dac").write_bytes(b"\x00" * 700)
    (tmp_path / "bad.toml").write_text("mass_kg = [\n")
    paths = {"bad": tmp_path / "bad.dac", "toml": tmp_path / "bad.toml",
             "csv": _event(tmp_path), "out": tmp_path / "out"}
    rc = main([a.format(**paths) for a in argv])
    cap = capsys.readouterr()
    assert rc != 0
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith(f"vmast {argv[0]}: error: ") and named in lines[0], lines[0]
    assert "Traceback" not in cap.err
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_traceback_on_request(tmp_path):
    (tmp_path / "bad.dac").write_bytes(b"\x00" * 700)
    with pytest.raises(ValueError, match="bad.dac"):
        main(["--traceback", "info", str(tmp_path / "bad.dac")])


def test_format_table_aligns_columns():
    text = format_table([["a", "1", "22"], ["long name", "333", "4"]], ["channel", "x", "y"])
    lines = text.splitlines()
    assert lines == ["channel      x   y",
                     "---------  ---  --",
                     "a            1  22",
                     "long name  333   4"]


def test_a_closed_pipe_ends_quietly(tmp_path):
    import subprocess

    names = [f"channel_{i}" for i in range(3000)]  # ~250 kB of table: more than a pipe holds
    cs = ChannelSet.from_array(np.random.default_rng(0).normal(size=(8, len(names))), names,
                               "N", 0.01)
    write_timeseries(tmp_path / "wide.npz", cs)
    proc = subprocess.Popen([sys.executable, "-m", "vmast.cli", "info", str(tmp_path / "wide.npz")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # like `| head -1`
    err = proc.stderr.read().decode()
    rc = proc.wait(timeout=120)
    assert first.decode().endswith("wide.npz: npz, 3000 channels\n")
    assert err == "" and rc in (0, 141), (rc, err)
