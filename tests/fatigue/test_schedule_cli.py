"""``vmast schedule``: the constant-amplitude check through files, --json, --vs-loads and
errors; the numbers are those of the Python API on the same files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vmast.cli import main
from vmast.cli.fatigue import _g
from vmast.fatigue import FatigueSettings, load_schedule, schedule_damage
from vmast.io import ChannelSet, read_timeseries, write_timeseries

S, N, R1, R2 = 1800.0, 40, 1200.0, 300.5


def sine_cycles(range_: float, n: int, *, per_cycle: int = 16, mean: float = 0.0) -> np.ndarray:
    one = np.cos(2.0 * np.pi * np.arange(per_cycle) / per_cycle)
    one[0], one[per_cycle // 2] = 1.0, -1.0
    return mean + 0.5 * range_ * np.concatenate([np.tile(one, n), [1.0]])


def _write_loads(folder: Path, event: str, scale: float = 1.0) -> None:
    x = sine_cycles(S * scale, N)
    write_timeseries(folder / f"{event}_loads.rsp",
                     ChannelSet.from_array(np.column_stack([x, 0.5 * x, x + 300.0]),
                                           ["F_A_z", "F_B_z", "F_C_x"], "N", 1 / 512, name=event))


@pytest.fixture()
def setup(tmp_path: Path) -> dict[str, Path]:
    for d, scale in (("base", 1.0), ("soft", 0.5)):
        (tmp_path / d).mkdir()
        _write_loads(tmp_path / d, "ev1", scale)
        _write_loads(tmp_path / d, "ev2", scale)
    (tmp_path / "base" / "other_loads.rsp").write_bytes(b"not an rpc file")  # ignored
    sched = tmp_path / "sched.toml"
    sched.write_text(f'name = "two events"\nequivalent_cycles = 2.0e6\n'
                     f'[[events]]\nevent = "ev1"\nrepeats = {R1}\n'
                     f'[[events]]\nevent = "ev2"\nrepeats = {R2}\n', encoding="utf-8")
    return {"base": tmp_path / "base", "soft": tmp_path / "soft", "sched": sched,
            "root": tmp_path}


def test_constant_amplitude_via_cli_equals_api(setup, capsys):
    out = setup["root"] / "s.json"
    assert main(["schedule", str(setup["sched"]), "--loads", str(setup["base"]), "--k", "5",
                 "--ref", "100", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    k, ref, n_eq = 5.0, 100.0, 2.0e6
    ch = doc["channels"]["F_A_z"]
    assert ch["damage"] == pytest.approx((R1 + R2) * N * (S / ref) ** k, rel=1e-12)
    assert ch["del"] == pytest.approx(S * ((R1 + R2) * N / n_eq) ** (1 / k), rel=1e-9)
    assert ch["shares"]["ev1"] == pytest.approx(100 * R1 / (R1 + R2), rel=1e-12)
    assert ch["shares"]["ev2"] == pytest.approx(100 * R2 / (R1 + R2), rel=1e-12)
    assert ch["units"] == "N"
    assert doc["settings"] == FatigueSettings(k=5, ref=100).to_dict()
    assert doc["loads"] == {"ev1": str(setup["base"] / "ev1_loads.rsp"),
                            "ev2": str(setup["base"] / "ev2_loads.rsp")}
    # the Python API on the same files gives the same numbers, exactly
    loads = {e: read_timeseries(setup["base"] / f"{e}_loads.rsp") for e in ("ev1", "ev2")}
    api = schedule_damage(loads, load_schedule(setup["sched"]), FatigueSettings(k=5, ref=100))
    assert {k: v for k, v in doc.items() if k != "loads"} == api.to_dict()

    assert main(["schedule", str(setup["sched"]), "--loads", str(setup["base"]), "--k", "5",
                 "--ref", "100"]) == 0
    text = capsys.readouterr().out
    assert "settings: k=5, ref=100 N, range, residue half, gate 0 N" in text
    assert "N_eq = 2e+06 cycles" in text
    line = next(ln for ln in text.splitlines() if ln.startswith("F_A_z"))
    assert line.split()[1:] == ["N", f"{ch['damage']:.4e}", _g(ch["del"]), "2e+06", "80.0",
                                "20.0"]


def test_vs_loads_ratios(setup, capsys):
    out = setup["root"] / "vs.json"
    assert main(["schedule", str(setup["sched"]), "--loads", str(setup["soft"]), "--vs-loads",
                 str(setup["base"]), "--channels", "F_A_z,F_C_x", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert list(doc["channels"]) == ["F_A_z", "F_C_x"]
    r = doc["vs"]["ratios"]
    assert r["F_A_z"]["del"] == pytest.approx(0.5, rel=1e-12)
    assert r["F_A_z"]["damage"] == pytest.approx(0.5 ** 5, rel=1e-12)
    assert r["F_C_x"]["del"] == pytest.approx(0.5, rel=1e-12)  # the mean does not count
    text = (main(["schedule", str(setup["sched"]), "--loads", str(setup["soft"]),
                  "--vs-loads", str(setup["base"])]), capsys.readouterr().out)[1]
    assert "DEL ratio" in text and "0.500" in text and "0.031" in text


def test_json_to_stdout(setup, capsys):
    assert main(["schedule", str(setup["sched"]), "--loads", str(setup["base"]),
                 "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["channels"]) == {"F_A_z", "F_B_z", "F_C_x"}


def test_errors_name_the_event_file_and_key(setup, capsys):
    (setup["soft"] / "ev2_loads.rsp").unlink()
    out = setup["root"] / "never.json"
    assert main(["schedule", str(setup["sched"]), "--loads", str(setup["soft"]),
                 "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert "events[1].event = 'ev2' (ev2_loads.rsp)" in err and "ev1_loads.rsp" in err
    assert not out.exists()
    assert main(["schedule", str(setup["sched"]), "--loads", str(setup["base"]),
                 "--vs-loads", str(setup["soft"])]) == 2
    assert "--vs-loads" in capsys.readouterr().err
    bad = setup["root"] / "bad.toml"
    bad.write_text('name = "x"\n[[events]]\nevent = "ev1"\nrepeats = -2\n', encoding="utf-8")
    assert main(["schedule", str(bad), "--loads", str(setup["base"])]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "events[0].repeats = -2" in err
    assert main(["schedule", str(setup["sched"]), "--loads", str(setup["root"] / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main(["schedule", str(setup["sched"]), "--loads", str(setup["base"]),
                 "--channels", "F_A_z,Q"]) == 2
    assert "no channel 'Q'" in capsys.readouterr().err
    assert main(["schedule", str(setup["sched"]), "--loads", str(setup["base"]),
                 "--k", "0"]) == 2
    assert "k (S-N exponent) must be > 0" in capsys.readouterr().err
