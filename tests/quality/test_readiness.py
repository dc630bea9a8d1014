"""Event status, reasons and the suggested channel map (core and ``vmast map``)."""

from __future__ import annotations

import pytest

from vmast.cli import main
from vmast.config import load_vehicle
from vmast.drivefile import make_drive_file
from vmast.errors import ConfigError
from vmast.io import Channel, ChannelSet, read_event, write_dac
from vmast.quality.readiness import (
    ChannelInfo,
    apply_mapping,
    event_readiness,
    suggest_mapping,
    vehicle_problems,
)
from vmast.synthetic import default_vehicle, make_event

TITLES = ["LHF acc x", "LHF acc y", "LHF acc z", "RHF acc x", "RHF acc y", "RHF acc z",
          "Subframe rear X", "Subframe rear Y", "Subframe rear Z"]


@pytest.fixture(scope="module")
def titled():
    se = make_event(duration_s=10.0, seed=2)
    chans = [Channel(t, "g", c.dt, c.data, meta={"title": t})
             for t, c in zip(TITLES, se.event.channels, strict=True)]
    return se, ChannelSet(chans, name="titled")


def test_real_wheel_forces_are_not_accelerations(real_data_dir):
    ev = read_event(real_data_dir / "kerb_lhfx.dac")
    st = event_readiness(ev.channels, {"PF": default_vehicle()})
    assert st.status == "not accelerations" and not st.runnable
    assert st.reasons == ("6 channels in N (forces): not accelerations; a drive file needs 9 "
                          "acceleration channels in g, m/s² or mm/s²",)


def test_status_ready_needs_mapping_drive_file_and_cannot_run(titled):
    se, ev = titled
    v = default_vehicle()
    assert event_readiness(se.event.channels, {"PF": v}).status == "ready"
    st = event_readiness(ev.channels, {"PF": v})
    assert st.status == "needs mapping"
    assert "'1' (A x)" in st.reasons[1] and "LHF acc x" in st.reasons[1]
    assert event_readiness(ev.channels).status == "needs mapping"
    drive = [ChannelInfo(f"{a}_{x}", units="mm", rate_hz=512, samples=100)
             for a in "ABC" for x in "xyz"]
    assert event_readiness(drive).status == "drive file"
    slow = [ChannelInfo(str(i), units="m/s^2", rate_hz=100.0, samples=1000) for i in range(9)]
    st = event_readiness(slow)
    assert st.status == "cannot run" and "100 Hz" in st.reasons[0]


def test_suggestion_from_titles_maps_and_runs(titled):
    se, ev = titled
    sug = suggest_mapping(ev.channels)
    assert sug.basis == "titles" and sug.complete
    assert sug.accelerometers["C"]["channels"] == TITLES[6:]
    m = {k: {"channels": v["channels"], "polarity": v["polarity"], "units": v["units"]}
         for k, v in sug.accelerometers.items()}
    v2 = apply_mapping(se.vehicle, m, name="PF mapped")
    assert vehicle_problems(ev.channels, v2) == []
    assert event_readiness(ev.channels, {"mapped": v2}).status == "ready"
    a = make_drive_file(ev, v2).drive
    b = make_drive_file(se.event, se.vehicle).drive
    assert abs(a["A_z"].data - b["A_z"].data).max() < 1e-12


def test_suggestion_from_numeric_ids_and_file_suffixes():
    ids = [ChannelInfo(str(i), units="g") for i in (12, 10, 11, 13, 14, 15, 16, 17, 18)]
    sug = suggest_mapping(ids)
    assert sug.basis == "numeric ids"
    assert sug.accelerometers["A"]["channels"] == ["10", "11", "12"]
    suffix = [ChannelInfo(f"{loc}{ax}", units="m/s²") for loc in ("lhf", "rhf", "sub")
              for ax in "xyz"]
    sug = suggest_mapping(suffix)
    assert sug.basis == "titles" and sug.accelerometers["B"]["channels"] == ["rhfx", "rhfy", "rhfz"]
    assert sug.accelerometers["B"]["units"] == ["m/s^2"] * 3
    partial = suggest_mapping(suffix[:6] + [ChannelInfo("other", units="N")])
    assert partial.missing == ["C_x", "C_y", "C_z"]


def test_per_channel_units_and_polarity_are_applied(titled):
    se, ev = titled
    chans = [c.with_data(c.data * 9.80665, units="m/s^2") if c.name == "LHF acc y" else c
             for c in ev.channels]
    chans = [c.with_data(-c.data) if c.name == "RHF acc z" else c for c in chans]
    sug = suggest_mapping(chans)
    m = {k: {"channels": v["channels"], "polarity": v["polarity"], "units": v["units"]}
         for k, v in sug.accelerometers.items()}
    assert m["A"]["units"] == ["g", "m/s^2", "g"]
    m["B"]["polarity"] = [1, 1, -1]
    v2 = apply_mapping(se.vehicle, m)
    a = make_drive_file(ChannelSet(chans), v2).drive
    b = make_drive_file(se.event, se.vehicle).drive
    assert abs(a["B_z"].data - b["B_z"].data).max() < 1e-9
    with pytest.raises(ConfigError, match="'N' is not an acceleration unit"):
        apply_mapping(se.vehicle, {"A": {"units": ["N", "g", "g"]}})
    with pytest.raises(ConfigError, match="already used"):
        apply_mapping(se.vehicle, {"A": {"channels": ["4", "5", "6"]}})


def test_cli_map_prints_suggestion_and_writes_vehicle(titled, tmp_path, capsys, pf24_dir):
    _, ev = titled
    for c in ev.channels:
        write_dac(tmp_path / f"lap_{c.name.replace(' ', '-')}.dac", c)
    out_toml = tmp_path / "mapped.toml"
    rc = main(["map", str(tmp_path), "--vehicle", str(pf24_dir / "vehicle.toml"),
               "--write", str(out_toml)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "status: needs mapping" in out and "suggested map (from titles)" in out
    assert any(line.split()[:5] == ["C", "z", "Subframe-rear-Z", "Subframe", "rear"]
               for line in out.splitlines())
    v = load_vehicle(out_toml)
    assert v.accelerometers["A"].channels == ("LHF-acc-x", "LHF-acc-y", "LHF-acc-z")
    assert v.mounts == load_vehicle(pf24_dir / "vehicle.toml").mounts


def test_cli_map_on_wheel_forces_says_what_is_missing(real_data_dir, pf24_dir, capsys):
    rc = main(["map", str(real_data_dir), "--event-name", "kerb", "--vehicle",
               str(pf24_dir / "vehicle.toml")])
    out = capsys.readouterr().out
    assert rc == 1
    assert "status: not accelerations" in out
    assert "missing: no channel found for C_x, C_y, C_z" in out


def test_a_listing_checks_each_channel_layout_against_each_vehicle_once(titled, monkeypatch):
    """``problems_cache``: the events of one listing that share a channel layout (ids,
    titles, units) are checked against each vehicle once; every status and reason is what
    the event alone gets."""
    import vmast.quality.readiness as rd

    se, ev = titled
    sug = suggest_mapping(ev.channels)
    m = {k: {"channels": v["channels"], "polarity": v["polarity"], "units": v["units"]}
         for k, v in sug.accelerometers.items()}
    vehicles = {"PF": se.vehicle, "mapped": apply_mapping(se.vehicle, m, name="PF mapped"),
                "other": default_vehicle()}
    short = make_event(duration_s=6.0, seed=5).event          # the layout of se.event
    in_ms2 = [ChannelInfo(c.name, units="m/s^2", rate_hz=c.fs, samples=c.n)
              for c in se.event.channels]                      # the same ids, other units
    events = [se.event.channels, ev.channels, short.channels, ev.channels, in_ms2,
              se.event.channels]
    alone = [event_readiness(chs, vehicles) for chs in events]
    calls = []
    real = rd.vehicle_problems
    monkeypatch.setattr(rd, "vehicle_problems", lambda infos, v: calls.append(v) or real(infos, v))
    cache: dict = {}
    listed = [event_readiness(chs, vehicles, problems_cache=cache) for chs in events]
    assert listed == alone
    assert {st.status for st in listed} == {"ready"} and listed[1].vehicles == ("mapped",)
    # three layouts (ids 1…9 in g, the titles in g, ids 1…9 in m/s²) × three vehicles
    assert len(calls) == 9 and len(cache) == 9
