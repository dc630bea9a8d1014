"""MAT, CSV and NPZ readers/writers and the read_timeseries/write_timeseries dispatch."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vmast.errors import FileFormatError, InputError
from vmast.io import (
    Channel,
    ChannelSet,
    read_csv,
    read_mat,
    read_npz,
    read_timeseries,
    write_csv,
    write_mat,
    write_npz,
    write_timeseries,
)

FORMATS = {".mat": (write_mat, read_mat), ".csv": (write_csv, read_csv),
           ".npz": (write_npz, read_npz)}


def _set(n=500, dt=1 / 512, t0=0.0, names=("A_x", "10", "009 LHF Wheel Fore/A"),
         units=("mm", "g", "N"), seed=0):
    rng = np.random.default_rng(seed)
    return ChannelSet.from_array(rng.normal(size=(n, len(names))) * 1e3, names, units, dt,
                                 t0=t0, name="ev")


@pytest.mark.parametrize("ext", list(FORMATS))
def test_double_precision_round_trip(tmp_path, ext):
    write, read = FORMATS[ext]
    cs = _set(t0=1.25)
    p = tmp_path / f"ev{ext}"
    write(p, cs)
    back = read(p)
    assert back.names == cs.names
    assert [c.units for c in back.channels] == ["mm", "g", "N"]
    assert back.t0 == 1.25
    if ext == ".csv":  # dt is derived from the printed time column
        assert back.dt == pytest.approx(cs.dt, rel=1e-12)
    else:
        assert back.dt == cs.dt
    np.testing.assert_array_equal(back.to_array(), cs.to_array())
    assert back.channels[0].meta["source"] == p.name


# names and units as people write them (letters, digits, punctuation, symbols; no
# whitespace or control characters, which CSV cells strip) and that MATLAB cell strings,
# CSV cells and npz string arrays all keep unchanged
cell_text = st.text(st.characters(min_codepoint=0x21, max_codepoint=0x24F,
                                  categories=("L", "N", "P", "S"),
                                  exclude_characters="[],\"'"), min_size=1, max_size=20)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(2, 300), names=st.lists(cell_text, min_size=1, max_size=4, unique=True),
       units=cell_text, seed=st.integers(0, 1000),
       fs=st.sampled_from([1.0, 100.0, 512.0, 800.0, 1000.0]),
       ext=st.sampled_from(list(FORMATS)))
def test_round_trip_property(tmp_path, n, names, units, seed, fs, ext):
    write, read = FORMATS[ext]
    rng = np.random.default_rng(seed)
    data = rng.standard_cauchy(size=(n, len(names)))
    cs = ChannelSet.from_array(data, names, units, 1.0 / fs)
    p = tmp_path / f"prop{ext}"
    write(p, cs)
    back = read(p)
    assert back.names == names and all(c.units == units for c in back.channels)
    np.testing.assert_array_equal(back.to_array(), data)
    assert back.fs == pytest.approx(fs, rel=1e-12)


def test_mat_layout_is_matlab_friendly(tmp_path):
    p = tmp_path / "m.mat"
    write_mat(p, _set(n=10))
    m = scipy.io.loadmat(p)
    assert m["A_x"].shape == (10, 1) and m["ch_10"].shape == (10, 1)
    assert "ch_009_LHF_Wheel_Fore_A" in m
    assert m["time"].shape == (10, 1) and m["dt"].item() == 1 / 512
    assert [str(s[0]) for s in m["channel_names"].ravel()] == ["A_x", "10",
                                                                "009 LHF Wheel Fore/A"]


def test_mat_from_elsewhere(tmp_path):
    """A file a MATLAB user saves: a time vector, signals, a matrix."""
    t = np.arange(200) / 100.0 + 3.0
    p = tmp_path / "user.mat"
    scipy.io.savemat(p, {"t": t, "force": np.sin(t).reshape(1, -1), "acc": np.c_[t, 2 * t],
                         "label": "run 3"})
    cs = read_mat(p)
    assert sorted(cs.names) == ["acc_1", "acc_2", "force"]
    assert cs.dt == pytest.approx(0.01, rel=1e-12) and cs.t0 == 3.0
    np.testing.assert_array_equal(cs["force"].data, np.sin(t))
    # a sample rate instead of a time vector, with units
    scipy.io.savemat(p, {"fs": 512.0, "x": np.arange(5.0), "units": np.array(["g"],
                                                                              dtype=object)})
    cs = read_mat(p)
    assert cs.fs == 512.0 and cs["x"].units == "g"


@pytest.mark.parametrize("content,msg", [
    ({"x": np.arange(5.0)}, "no sample interval"),
    ({"dt": -1.0, "x": np.arange(5.0)}, "must be positive"),
    ({"fs": 0.0, "x": np.arange(5.0)}, "must be positive"),
    ({"t": np.array([0.0, 1.0, 3.0]), "x": np.arange(3.0)}, "not equally spaced"),
    ({"dt": 0.1, "x": np.arange(5.0), "y": np.arange(6.0)}, "has 6 samples"),
    ({"dt": 0.1, "x": np.array([1.0, np.nan, 2.0])}, "NaN or infinite"),
    ({"dt": 0.1}, "no numeric channel"),
    ({"dt": 0.1, "channel_vars": np.array(["a"], dtype=object)}, "'a' is missing"),
])
def test_mat_bad_input(tmp_path, content, msg):
    p = tmp_path / "bad.mat"
    scipy.io.savemat(p, content)
    with pytest.raises(FileFormatError, match=rf"bad\.mat: .*{msg}"):
        read_mat(p)


@pytest.mark.parametrize("content,msg", [(b"", "empty"), (b"not a mat file" * 20, "not a readable")])
def test_mat_not_a_mat_file(tmp_path, content, msg):
    p = tmp_path / "x.mat"
    p.write_bytes(content)
    with pytest.raises(FileFormatError, match=msg):
        read_mat(p)


def test_csv_layout_and_foreign_files(tmp_path):
    p = tmp_path / "c.csv"
    write_csv(p, _set(n=3, names=("A_x", "a,b"), units=("mm", "")))
    lines = p.read_text().splitlines()
    assert lines[0] == 'time [s],A_x [mm],"a,b []"' and len(lines) == 4
    # a file from a spreadsheet: semicolons, comment, no units, rounded times
    p.write_text("# exported\ntime;F1;F2 [N]\n0.0000;1;2\n0.0020;3;4\n0.0039;5;6\n")
    cs = read_csv(p)
    assert cs.names == ["F1", "F2"] and cs["F2"].units == "N" and cs["F1"].units == ""
    assert cs.dt == pytest.approx(0.00195, rel=1e-12)
    np.testing.assert_array_equal(cs["F2"].data, [2, 4, 6])


def test_mat_single_struct_reads_its_fields(tmp_path):
    p = tmp_path / "s.mat"
    t = np.arange(50) / 200.0
    scipy.io.savemat(p, {"run": {"t": t, "F_A_z": np.sin(t), "F_B_z": np.cos(t)}})
    cs = read_mat(p)
    assert cs.names == ["F_A_z", "F_B_z"] and cs.fs == pytest.approx(200.0, rel=1e-12)
    np.testing.assert_array_equal(cs["F_B_z"].data, np.cos(t))
    # two variables beside each other are not unpacked: a struct is not a channel
    scipy.io.savemat(p, {"run": {"t": t}, "other": {"t": t}})
    with pytest.raises(FileFormatError, match=r"s\.mat: "):
        read_mat(p)


def test_csv_units_row_and_decimal_commas(tmp_path):
    p = tmp_path / "c.csv"
    # names in one row, units in the next (as some tools export)
    p.write_text('"Time","F_A_z","acc"\n"s","N","[g]"\n0,1,5\n0.5,2,6\n1.0,3,7\n')
    cs = read_csv(p)
    assert cs.names == ["F_A_z", "acc"] and [c.units for c in cs.channels] == ["N", "g"]
    assert cs.dt == 0.5
    np.testing.assert_array_equal(cs["acc"].data, [5, 6, 7])
    # a spreadsheet in a decimal-comma locale: ";" separators, "0,5" numbers
    p.write_text("time [s];F [N]\n0,0;1,5\n0,01;-2,25\n0,02;3\n")
    cs = read_csv(p)
    assert cs.dt == pytest.approx(0.01, rel=1e-12)
    np.testing.assert_array_equal(cs["F"].data, [1.5, -2.25, 3.0])
    # a bad cell is still named by its line in the file
    p.write_text("time;F\n[s];[kN]\n0;1\n0,01;2\n0,02;x\n")
    with pytest.raises(FileFormatError, match=r"c\.csv: line 5, column 'F': 'x'"):
        read_csv(p)
    # a first data row is never taken for units
    p.write_text("time,F\n0,1\n1,2\n")
    assert read_csv(p)["F"].units == "" and read_csv(p).n == 2


@pytest.mark.parametrize("text,msg", [
    ("", "empty"),
    ("time [s],a\n", "at least two"),
    ("time [s],a\n0,1\n", "at least two"),
    ("time\n0\n1\n", "at least one channel"),
    ("time,a\n0,1\n1,x\n", r"line 3, column 'a': 'x' is not a number"),
    ("time,a\n0,1\n1,\n", r"line 3, column 'a': '' is not a number"),
    ("time,a\n0,1\n1,nan\n", "not finite"),
    ("time,a\n0,1\n1,2,3\n", "line 3 has 3 columns"),
    ("time,a\n0,1\n1,2\n3,3\n", "not equally spaced"),
    ("time,a\n1,1\n0,2\n", "does not increase"),
])
def test_csv_bad_input(tmp_path, text, msg):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(FileFormatError, match=rf"bad\.csv: .*{msg}"):
        read_csv(p)


def test_npz_bad_input(tmp_path):
    p = tmp_path / "bad.npz"
    np.savez(p, data=np.ones((3, 2)), names=np.array(["a", "b"]))
    with pytest.raises(FileFormatError, match=r"bad\.npz: .*misses.*units, dt, t0"):
        read_npz(p)
    np.savez(p, data=np.ones((3, 2)), names=np.array(["a"]), units=np.array(["u"]), dt=0.1,
             t0=0.0)
    with pytest.raises(FileFormatError, match="does not match"):
        read_npz(p)
    np.savez(p, data=np.ones((3, 1)), names=np.array(["a"]), units=np.array(["u"]), dt=0.0,
             t0=0.0)
    with pytest.raises(FileFormatError, match="dt = 0.0"):
        read_npz(p)
    np.savez(p, data=np.array([[1.0], [np.inf]]), names=np.array(["a"]), units=np.array(["u"]),
             dt=0.1, t0=0.0)
    with pytest.raises(FileFormatError, match="NaN or infinite"):
        read_npz(p)
    p.write_bytes(b"garbage")
    with pytest.raises(FileFormatError, match="not a readable npz"):
        read_npz(p)


@pytest.mark.parametrize("ext", [".dac", ".rsp", ".drv", ".tim", ".rpc", ".mat", ".csv", ".npz",
                                 ""])
def test_dispatch_round_trip(tmp_path, ext):
    cs = _set(n=300, names=("A_x",), units=("mm",)) if ext == ".dac" else _set(n=300)
    p = tmp_path / f"drive{ext}"
    written = write_timeseries(p, cs)
    assert all(w.exists() for w in written)
    back = read_timeseries(p)

    def stored(name):  # a folder of DACs names the files (and ids) file-system safe
        return name.replace("/", "-").replace(" ", "-") if ext == "" else name

    assert sorted(back.names) == sorted(stored(nm) for nm in cs.names)
    float32 = ext in (".dac", ".rsp", ".drv", ".tim", ".rpc", "")
    for name in cs.names:
        want = cs[name].data.astype(np.float32) if float32 else cs[name].data
        got = back[stored(name)]
        np.testing.assert_array_equal(got.data, want)
        assert got.units == cs[name].units


def test_drv_is_a_drive_file(tmp_path):
    from vmast.io.rpc3 import parse_header
    write_timeseries(tmp_path / "d.drv", _set(n=10))
    assert parse_header((tmp_path / "d.drv").read_bytes())[0]["TIME_TYPE"] == "DRIVE"


def test_dispatch_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_timeseries(tmp_path / "nope.dac")
    (tmp_path / "x.xlsx").write_bytes(b"1")
    with pytest.raises(FileFormatError, match=r"x\.xlsx: unknown time-history file type"):
        read_timeseries(tmp_path / "x.xlsx")
    with pytest.raises(InputError, match="unknown time-history file type"):
        write_timeseries(tmp_path / "y.xlsx", _set(n=5))
    with pytest.raises(InputError, match="holds one channel"):
        write_timeseries(tmp_path / "y.dac", _set(n=5))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.xlsx"]


def test_folder_write_validates_everything_first(tmp_path):
    good = Channel(name="a", units="", dt=0.1, data=np.ones(5))
    bad = Channel(name="b", units="", dt=0.1, data=[1.0, 2.0, 1e40, 0.0, 0.0])
    with pytest.raises(InputError, match="overflows float32"):
        write_timeseries(tmp_path / "out", ChannelSet([good, bad]))
    assert not (tmp_path / "out").exists()
