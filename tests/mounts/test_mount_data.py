"""Bad bushing-test data: one clear error naming the file, the row and the column."""

from __future__ import annotations

import numpy as np
import pytest

from vmast.config import load_powertrain
from vmast.errors import ConfigError, FileFormatError, InputError
from vmast.mounts.data import parse_sine_test, parse_test_table, table_from_files
from vmast.mounts.fit import fit_mount

HEADER = "frequency_hz, amplitude_mm, stiffness_n_per_mm, loss_angle_deg\n"


def table_text(rows, header=HEADER):
    return header + "".join(", ".join(str(v) for v in r) + "\n" for r in rows)


GOOD = [(f, a, 500.0 + 2 * f, 5.0 + 0.05 * f) for a in (0.1, 1.0) for f in (1, 2, 5, 10, 20, 50)]


def test_good_table_parses_with_comments_and_semicolons():
    text = "# lab export, axis z\n" + table_text(GOOD).replace(", ", ";")
    t = parse_test_table(text.encode(), source="lab.csv")
    assert len(t) == 12 and t.rows[0] == 3
    assert np.allclose(t.amplitudes_mm, [0.1, 1.0])


@pytest.mark.parametrize("row, col, value, expect", [
    (3, 3, "nan", "row 5, column loss_angle_deg: 'nan' is not a finite number"),
    (0, 2, "-120.0", "row 2, column stiffness_n_per_mm: -120 must be positive"),
    (7, 3, "95", "row 9, column loss_angle_deg: 95 must lie in (-90, 90)"),
    (4, 3, "-90", "row 6, column loss_angle_deg: -90 must lie in (-90, 90)"),
    (2, 0, "abc", "row 4, column frequency_hz: 'abc' is not a number"),
    (5, 1, "0", "row 7, column amplitude_mm: 0 must be positive"),
    (1, 2, "inf", "row 3, column stiffness_n_per_mm: 'inf' is not a finite number"),
])
def test_bad_values_name_file_row_column(row, col, value, expect):
    rows = [list(r) for r in GOOD]
    rows[row][col] = value
    with pytest.raises(FileFormatError) as e:
        parse_test_table(table_text(rows).encode(), source="lab.csv")
    assert str(e.value).startswith("lab.csv: ")
    assert expect in str(e.value)


def test_missing_column_and_short_row():
    with pytest.raises(FileFormatError, match=r"lab.csv: line 1: missing column\(s\) "
                                              r"loss_angle_deg"):
        parse_test_table(b"frequency_hz, amplitude_mm, stiffness_n_per_mm\n1, 1, 1\n",
                         source="lab.csv")
    with pytest.raises(FileFormatError, match="lab.csv: row 3: 3 values"):
        parse_test_table((HEADER + "1, 1, 500, 5\n1, 1, 500\n").encode(), source="lab.csv")
    with pytest.raises(FileFormatError, match="lab.csv: line 1: unknown column"):
        parse_test_table(HEADER.replace("\n", ", temp_c\n").encode() + b"1,1,1,1,20\n",
                         source="lab.csv")
    with pytest.raises(FileFormatError, match="lab.csv: no data rows"):
        parse_test_table(HEADER.encode(), source="lab.csv")


def test_fewer_points_than_parameters():
    t = parse_test_table(table_text(GOOD[:4]).encode(), source="lab.csv")
    with pytest.raises(InputError, match=r"lab.csv: 4 test point\(s\) \(rows 2–5, columns "
                                         r"stiffness_n_per_mm, loss_angle_deg\) for 8 model "
                                         r"parameters"):
        fit_mount(t, n_maxwell=3)


def test_one_amplitude_with_slip():
    t = parse_test_table(table_text(GOOD[:6]).encode(), source="lab.csv")
    with pytest.raises(InputError, match=r"lab.csv: rows 2–7, column amplitude_mm: one "
                                         r"amplitude only \(0.1 mm\); slip elements"):
        fit_mount(t, n_maxwell=1, n_slip=1)


def test_several_preloads_need_a_choice():
    rows = [(*r, 100.0 if i < 6 else 400.0) for i, r in enumerate(GOOD)]
    text = table_text(rows, HEADER.replace("\n", ", preload_n\n"))
    t = parse_test_table(text.encode(), source="lab.csv")
    with pytest.raises(InputError, match="column preload_n: several preloads"):
        fit_mount(t, n_maxwell=1)
    sel = table_from_files([("lab.csv", text.encode())], preload_n=400.0)
    assert len(sel) == 6 and np.all(sel.preload_n == 400.0)
    with pytest.raises(InputError, match="no rows at 250 N"):
        table_from_files([("lab.csv", text.encode())], preload_n=250.0)


def test_sine_test_bad_time_column():
    text = "time_s, displacement_mm, force_n\n" + "".join(
        f"{0.001 * i if i != 30 else 0.0285}, {np.sin(0.1 * i):.5f}, {np.sin(0.1 * i):.5f}\n"
        for i in range(60))
    with pytest.raises(FileFormatError, match=r"s.csv: row 32, column time_s: 0.0285 does not "
                                              r"increase"):
        parse_sine_test(text.encode(), source="s.csv")


def test_mixing_tables_and_sine_tests_is_refused():
    sine = "time_s, displacement_mm, force_n\n" + "".join(
        f"{0.001 * i}, {np.sin(0.3 * i):.5f}, {np.sin(0.3 * i):.5f}\n" for i in range(200))
    with pytest.raises(InputError, match="either one test table or sine-test"):
        table_from_files([("t.csv", table_text(GOOD)), ("s.csv", sine)])


def test_powertrain_dynamic_tables_validate(tmp_path):
    base = (tmp_path / "pt.toml")
    text = """mass_kg = 100.0
cm_mm = [0.0, 0.0, 0.0]
[inertia_kg_mm2]
xx = 1e6
yy = 1e6
zz = 1e6
[mounts.A]
location_mm = [0.0, 0.0, 0.0]
stiffness_n_per_mm = [100.0, 100.0, 100.0]
[mounts.A.dynamic.z]
maxwell = [{ stiffness_n_per_mm = 300.0, damping_n_s_per_mm = -1.2 }]
"""
    base.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_powertrain(base)
    assert str(base) in str(e.value)
    assert "mounts.A.dynamic.z.maxwell[0].damping_n_s_per_mm = -1.2: must be positive" \
        in str(e.value)
    base.write_text(text.replace("-1.2", "1.2") + "[mounts.A.hydro.q]\nstiffness_n_per_mm = 1\n"
                    "mass_kg = 1\ndamping_n_s_per_mm = 1\n")
    with pytest.raises(ConfigError, match=r"mounts.A.hydro.q"):
        load_powertrain(base)
    base.write_text(text.replace("-1.2", "1.2") + "[mounts.A.hydro.z]\nstiffness_n_per_mm = 1\n"
                    "mass_kg = 0\ndamping_n_s_per_mm = 1\n")
    with pytest.raises(ConfigError, match=r"mounts.A.hydro.z.mass_kg = 0: must be positive"):
        load_powertrain(base)
