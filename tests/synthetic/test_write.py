"""Writing a synthetic event folder: DAC files in g, vehicle file, ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vmast.config import load_vehicle
from vmast.synthetic import make_event, write_event

dac = pytest.importorskip("vmast.io.dac")


@pytest.fixture(scope="module")
def ev():
    return make_event(duration_s=4.0, seed=9, ramp_s=0.5, dc_coupled=True)


def test_write_event_folder(tmp_path, ev):
    out = write_event(tmp_path / "ev", ev, name="syn")
    files = sorted(p.name for p in out.iterdir())
    assert files == sorted([f"syn_{k}.dac" for k in range(1, 10)] + ["vehicle.toml", "truth"])
    # DAC channels in g, float32 precision
    for cid in ev.event.names:
        ch = dac.read_dac(out / f"syn_{cid}.dac")
        assert ch.units.strip() == "g"
        assert ch.n == ev.event.n and ch.dt == pytest.approx(ev.event.dt, rel=1e-6)
        np.testing.assert_allclose(ch.data, ev.event[cid].data, rtol=1e-6, atol=1e-6)
    veh = load_vehicle(out / "vehicle.toml")
    assert veh == ev.vehicle and veh.input.dc_coupled
    meta = json.loads((out / "truth" / "syn_truth.json").read_text())
    assert meta["params"]["seed"] == 9
    assert meta["truth"]["drive"]["channels"] == ev.truth_drive.names
    for rel in meta["files"]:
        assert (out / rel).is_file(), rel
    assert (out / "truth" / "syn_drive.npz").is_file()
    # nothing temporary left behind
    assert not [p for p in out.rglob(".*")]


def test_truth_drive_round_trips(tmp_path, ev):
    out = write_event(tmp_path / "ev", ev)
    rpc = pytest.importorskip("vmast.io.rpc3")
    rsp = out / "truth" / "synthetic_drive.rsp"
    if not rsp.exists():
        pytest.skip("RPC III writer not available")
    chans = rpc.read_rpc3(rsp)
    assert [c.name for c in chans] == ev.truth_drive.names
    for c in chans:
        np.testing.assert_allclose(c.data, ev.truth_drive[c.name].data, rtol=1e-6, atol=1e-6)


def test_truth_files_read_back(tmp_path, ev):
    from vmast.io import read_timeseries
    out = write_event(tmp_path / "ev", ev)
    drive = read_timeseries(out / "truth" / "synthetic_drive.npz")
    assert drive.names == ev.truth_drive.names
    np.testing.assert_array_equal(drive.to_array(), ev.truth_drive.to_array())
    allt = read_timeseries(out / "truth" / "synthetic_truth.npz")
    np.testing.assert_array_equal(allt.to_array(["euler_roll", "euler_pitch", "euler_yaw"]),
                                  ev.truth_euler.to_array())
    assert allt["flex_A_x"].units == "mm" and allt["omega_x"].units == "deg/s"


def test_bad_name_writes_nothing(tmp_path, ev):
    from vmast.errors import InputError
    with pytest.raises(InputError, match="name"):
        write_event(tmp_path / "ev", ev, name="a/b")
    assert not (tmp_path / "ev").exists() or not any((tmp_path / "ev").iterdir())


def test_rewriting_an_event_replaces_it(tmp_path):
    from vmast.io import read_event
    folder = tmp_path / "ev"
    write_event(folder, make_event(duration_s=3.0, ramp_s=0.5, gyro=True))
    (folder / "other_1.dac").write_bytes(b"not ours")
    ev = make_event(duration_s=2.0, ramp_s=0.5)
    write_event(folder, ev)
    assert not (folder / "synthetic_10.dac").exists()
    assert (folder / "other_1.dac").read_bytes() == b"not ours"
    from vmast.io import discover_events
    src = [s for s in discover_events(folder) if s.name == "synthetic"][0]
    event = read_event(src)
    assert event.names == ev.event.names and event.n == ev.event.n
