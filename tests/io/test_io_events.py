"""Event discovery: <event>_<channel id>.dac folders and RPC III files."""

from __future__ import annotations

import numpy as np
import pytest

from vmast.errors import FileFormatError, InputError
from vmast.io import (
    Channel,
    ChannelSet,
    EventSource,
    discover_events,
    read_event,
    split_event_filename,
    write_dac,
    write_rpc3,
)


def _ch(name="x", n=64, dt=1 / 512, seed=0):
    rng = np.random.default_rng(seed)
    return Channel(name=name, units="g", dt=dt, data=rng.normal(size=n))


@pytest.mark.parametrize("fname,event,chan", [
    ("lap_cpg010_10.dac", "lap_cpg010", "10"),
    ("lap_cpg010_1.DAC", "lap_cpg010", "1"),
    ("/some/where/kerb_lhfz.dac", "kerb", "lhfz"),
    ("a_b", "a", "b"),
])
def test_split_event_filename(fname, event, chan):
    assert split_event_filename(fname) == (event, chan)


@pytest.mark.parametrize("fname", ["lap.dac", "_1.dac", "lap_.dac"])
def test_split_event_filename_refuses(fname):
    with pytest.raises(InputError, match="<event>_<channel id>"):
        split_event_filename(fname)


def _thesis_folder(tmp_path, n=64):
    for cid in range(1, 13):  # 1..12, to check the natural (numeric) order
        write_dac(tmp_path / f"lap_cpg010_{cid}.dac", _ch(f"acc {cid}", n=n, seed=cid))
    for cid in range(1, 4):
        write_dac(tmp_path / f"kerb_{cid}.dac", _ch(n=32, seed=cid), byteorder="big")
    write_rpc3(tmp_path / "pothole.rsp", [_ch("P1"), _ch("P2", seed=9)])
    (tmp_path / "notes.txt").write_text("not data")
    return tmp_path


def test_discover_events(tmp_path):
    events = discover_events(_thesis_folder(tmp_path))
    assert [e.name for e in events] == ["kerb", "lap_cpg010", "pothole"]
    kerb, lap, pothole = events
    assert lap.kind == "dac" and lap.channel_ids == tuple(str(i) for i in range(1, 13))
    assert [p.name for p in lap.files][:3] == ["lap_cpg010_1.dac", "lap_cpg010_2.dac",
                                               "lap_cpg010_3.dac"]
    assert pothole.kind == "rpc3" and pothole.files == (tmp_path / "pothole.rsp",)
    # an RPC III file's channel ids are its channel names, known from the header
    assert pothole.channel_ids == ("P1", "P2")
    assert isinstance(kerb, EventSource)


def test_read_event_dac(tmp_path):
    folder = _thesis_folder(tmp_path)
    lap = read_event(folder, name="lap_cpg010")
    assert isinstance(lap, ChannelSet) and lap.name == "lap_cpg010"
    assert lap.names == [str(i) for i in range(1, 13)]
    ch = lap["10"]
    assert ch.meta["title"] == "acc 10" and ch.meta["source"] == "lap_cpg010_10.dac"
    assert ch.meta["channel_id"] == "10" and ch.meta["header_stats"]["mean"] is not None
    np.testing.assert_array_equal(ch.data, _ch(n=64, seed=10).data.astype(np.float32))
    # the same event from one of its files, and from its EventSource
    assert read_event(folder / "lap_cpg010_3.dac").names == lap.names
    src = [e for e in discover_events(folder) if e.name == "kerb"][0]
    assert read_event(src).names == ["1", "2", "3"]


def test_read_event_rpc3(tmp_path):
    folder = _thesis_folder(tmp_path)
    ev = read_event(folder / "pothole.rsp")
    assert ev.name == "pothole" and ev.names == ["P1", "P2"]
    assert ev["P2"].meta["source"] == "pothole.rsp" and ev["P2"].meta["channel"] == 2
    assert read_event(folder, name="pothole").names == ["P1", "P2"]


def test_read_event_folder_needs_a_name(tmp_path):
    folder = _thesis_folder(tmp_path)
    with pytest.raises(InputError, match="holds 3 events.*kerb, lap_cpg010, pothole"):
        read_event(folder)
    with pytest.raises(InputError, match="no event 'lap'"):
        read_event(folder, name="lap")
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(InputError, match="no DAC or RPC III files"):
        read_event(tmp_path / "empty_dir")


def test_unequal_rate_or_length_names_the_file(tmp_path):
    write_dac(tmp_path / "ev_1.dac", _ch())
    write_dac(tmp_path / "ev_2.dac", _ch(dt=1 / 256))
    with pytest.raises(FileFormatError, match=r"ev_2\.dac: sampled at 256 Hz but ev_1\.dac"):
        read_event(tmp_path)
    write_dac(tmp_path / "ev_2.dac", _ch(n=65))
    with pytest.raises(FileFormatError, match=r"ev_2\.dac: 65 samples but ev_1\.dac"):
        read_event(tmp_path)


def test_bad_file_in_event_names_it(tmp_path):
    write_dac(tmp_path / "ev_1.dac", _ch())
    (tmp_path / "ev_2.dac").write_bytes(b"\0" * 100)
    with pytest.raises(FileFormatError, match=r"ev_2\.dac"):
        read_event(tmp_path)


def test_rpc3_duplicate_names(tmp_path):
    write_rpc3(tmp_path / "d.rsp", [_ch("same"), _ch("same", seed=1)])
    with pytest.raises(FileFormatError, match=r"d\.rsp: .*'same' appears more than once"):
        read_event(tmp_path / "d.rsp")


def test_file_without_underscore_is_its_own_event(tmp_path):
    write_dac(tmp_path / "single.dac", _ch("only"))
    (ev,) = discover_events(tmp_path)
    assert ev.name == "single" and ev.channel_ids == ("single",)
    assert read_event(tmp_path / "single.dac").names == ["single"]


def test_folder_written_by_write_timeseries_reads_as_one_event(tmp_path):
    from vmast.io import read_timeseries, write_timeseries
    cs = ChannelSet.from_array(np.arange(18.0).reshape(3, 6),
                               ["A_x", "A_y", "A_z", "B_x", "B_y", "B_z"], "mm", 0.01)
    write_timeseries(tmp_path / "drive", cs)
    back = read_timeseries(tmp_path / "drive")
    assert back.name == "drive" and sorted(back.names) == sorted(cs.names)
    np.testing.assert_array_equal(back["B_y"].data, cs["B_y"].data)
    # the plain last-underscore rule (the contract of split_event_filename) still holds
    assert [e.name for e in discover_events(tmp_path / "drive")] == ["drive_A", "drive_B"]


def test_not_a_folder(tmp_path):
    with pytest.raises(InputError, match="not a folder"):
        discover_events(tmp_path / "missing")


def test_rpc3_channel_ids_from_the_header_match_the_read_event(tmp_path):
    # a header of several blocks (many channels) and a corrupt file beside it
    write_rpc3(tmp_path / "many.rsp", [_ch(f"ch {i}", seed=i) for i in range(40)])
    (tmp_path / "broken.rsp").write_bytes(b"FORMAT not really")
    events = {e.name: e for e in discover_events(tmp_path)}
    assert events["many"].channel_ids == tuple(read_event(events["many"]).names)
    assert len(events["many"].channel_ids) == 40
    assert events["broken"].channel_ids == ()
    with pytest.raises(FileFormatError, match=r"broken\.rsp"):
        read_event(events["broken"])


def test_rpc3_channel_ids_of_the_real_files(real_data_dir):
    for e in discover_events(real_data_dir):
        if e.kind == "rpc3":
            assert e.channel_ids and e.channel_ids == tuple(read_event(e).names), e.name
