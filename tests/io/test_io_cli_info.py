"""`vmast info`: the per-channel table, JSON, and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from vmast.cli import main
from vmast.io import ChannelSet, write_timeseries


def test_info_table(tmp_path, capsys):
    cs = ChannelSet.from_array(np.c_[np.full(1000, 2.0), np.arange(1000.0)], ["A_x", "B_z"],
                               ["mm", "g"], 1 / 512)
    write_timeseries(tmp_path / "ev.csv", cs)
    assert main(["info", str(tmp_path / "ev.csv")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].endswith("ev.csv: csv, 2 channels")
    assert out[1].split() == ["id", "title", "units", "samples", "rate", "[Hz]", "mean", "std",
                              "min", "max", "rms"]
    assert out[3].split() == ["A_x", "A_x", "mm", "1000", "512", "2", "0", "2", "2", "2"]
    row = out[4].split()
    assert row[:5] == ["B_z", "B_z", "g", "1000", "512"]
    assert float(row[5]) == 499.5 and float(row[6]) == float(f"{np.arange(1000.0).std(ddof=1):.6g}")
    assert float(row[7]) == 0 and float(row[8]) == 999


def test_info_real_kerb(real_data_dir, capsys):
    assert main(["info", "--json", str(real_data_dir / "kerb_lhfz.dac")]) == 0
    (ch,) = json.loads(capsys.readouterr().out)["channels"]
    assert ch["samples"] == 4001 and ch["rate_hz"] == 800.0 and round(ch["mean"]) == 5896
    assert ch["units"] == "N"
    assert main(["info", str(real_data_dir / "kerb_lhfz.dac")]) == 0
    row = capsys.readouterr().out.splitlines()[3]
    assert "4001" in row and " 800 " in row and "5895.58" in row
    # the same channel with its id (from the file name) and its title (from the header)
    assert row.split()[:5] == ["lhfz", "001", "LHF", "Wheel", "Vertic"]
    assert main(["info", str(real_data_dir)]) == 0
    folder = capsys.readouterr().out
    assert any(line.split()[:5] == ["lhfz", "001", "LHF", "Wheel", "Vertic"]
               for line in folder.splitlines())


def test_info_folder_lists_every_event(real_data_dir, capsys):
    assert main(["info", str(real_data_dir)]) == 0
    out = capsys.readouterr().out
    assert "kerb: dac, 6 channels" in out and "test1.rsp: rpc3, 5 channels" in out


def test_info_bad_file_one_line_nonzero_exit(tmp_path):
    bad = tmp_path / "broken.dac"
    bad.write_bytes(b"\x01" * 600)
    proc = subprocess.run([sys.executable, "-m", "vmast.cli", "info", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "broken.dac" in lines[0] and "Traceback" not in proc.stderr


def test_info_missing_file(tmp_path, capsys):
    assert main(["info", str(tmp_path / "nope.rsp")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope.rsp" in err[0]
