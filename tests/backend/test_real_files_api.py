"""Real nCode files (``../shared/data/real``) through the upload API."""

from __future__ import annotations

import numpy as np
import pytest

from tests.backend.factories import upload_event


def test_upload_real_dac_event(client, real_data_dir):
    paths = sorted(real_data_dir.glob("kerb_*.dac"))
    assert len(paths) == 6
    r = upload_event(client, [(p.name, p.read_bytes()) for p in paths])
    assert r.status_code == 201, r.text
    ev = r.json()
    assert ev["name"] == "kerb" and ev["kind"] == "dac"
    assert [c["name"] for c in ev["channels"]] == ["lhfx", "lhfy", "lhfz", "lhrx", "lhry", "lhrz"]
    assert all(c["samples"] == 4001 and c["rate"] == pytest.approx(800.0) and c["units"] == "N"
               for c in ev["channels"])
    assert ev["channels"][0]["title"].startswith("009 LHF Wheel Fore")
    from vmast.io import read_dac

    for p in paths:
        stats = read_dac(p).meta["header_stats"]
        ch = p.stem.split("_", 1)[1]
        y = np.asarray(client.get(f"/api/events/{ev['id']}/channels/{ch}").json()["y"])
        assert y.max() == pytest.approx(stats["max"], rel=1e-6)
        assert y.min() == pytest.approx(stats["min"], rel=1e-6)
        assert y.mean() == pytest.approx(stats["mean"], rel=1e-4, abs=1e-3 * np.abs(y).max())


def test_upload_real_rpc3_event(client, real_data_dir):
    p = real_data_dir / "SignalExample.rsp"
    r = upload_event(client, [(p.name, p.read_bytes())])
    assert r.status_code == 201, r.text
    ev = r.json()
    assert ev["kind"] == "rpc3" and ev["name"] == "SignalExample"
    assert [c["name"] for c in ev["channels"]][:2] == ["FDO_54xLoc_sh", "ACC_76zGlob"]
    assert ev["channels"][1]["units"] == "m/s^2" and ev["duration_s"] == pytest.approx(8.192)
    from vmast.io import read_rpc3

    ref = read_rpc3(p)[4]
    y = client.get(f"/api/events/{ev['id']}/channels/{ref.name}").json()["y"]
    np.testing.assert_array_equal(y, ref.data)
