"""Bushing test data: dynamic-stiffness tables and sine-test time histories.

Two forms, both CSV as elastomer test rigs export them (``docs/mounts.md``):

* a **test table** with columns ``frequency_hz, amplitude_mm, stiffness_n_per_mm,
  loss_angle_deg`` and optionally ``preload_n``: the dynamic-stiffness magnitude |K*| [N/mm] and
  loss angle δ [deg] per frequency and amplitude (amplitude = peak A of ``x = A sin ωt``, not
  peak-to-peak; δ = arg K*, positive for a dissipating mount);
* a **sine test** with columns ``time_s, displacement_mm, force_n``, one file per test point;
  :func:`sine_test_point` reduces it to one table row by the first harmonic over whole cycles
  after the transient.

The parsers take bytes (files, uploads) and a ``source`` name for messages; every problem is one
:class:`vmast.errors.FileFormatError` naming the file, the row (line number in the file, the
header being line 1 unless comment lines precede it) and the column.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

import numpy as np

from vmast.errors import FileFormatError, InputError

__all__ = ["TestTable", "SineTest", "parse_test_table", "parse_sine_test", "parse_mount_test",
           "table_from_files",
           "sine_test_point", "table_from_points", "TABLE_COLUMNS", "SINE_COLUMNS"]

TABLE_COLUMNS = ("frequency_hz", "amplitude_mm", "stiffness_n_per_mm", "loss_angle_deg")
OPTIONAL_COLUMNS = ("preload_n",)
SINE_COLUMNS = ("time_s", "displacement_mm", "force_n")


@dataclass(frozen=True, eq=False)
class TestTable:
    """Dynamic-stiffness test points of one mount axis.

    Attributes
    ----------
    source : str                      file name (for messages)
    frequency_hz, amplitude_mm : (n,) arrays [Hz], [mm]
    stiffness_n_per_mm : (n,) array [N/mm]  |K*|
    loss_angle_deg : (n,) array [deg]       δ
    preload_n : (n,) array [N] or None
    rows : (n,) int array             line numbers in the file (or file index for sine tests)
    row_sources : tuple of str        per row, the file it came from
    """

    __test__ = False  # not a pytest class

    source: str
    frequency_hz: np.ndarray
    amplitude_mm: np.ndarray
    stiffness_n_per_mm: np.ndarray
    loss_angle_deg: np.ndarray
    preload_n: np.ndarray | None = None
    rows: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    row_sources: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.frequency_hz.shape[0])

    @property
    def complex_stiffness(self) -> np.ndarray:
        """``K* = |K*| e^(iδ)`` [N/mm]."""
        return self.stiffness_n_per_mm * np.exp(1j * np.radians(self.loss_angle_deg))

    @property
    def amplitudes_mm(self) -> np.ndarray:
        return np.unique(self.amplitude_mm)

    def subset(self, mask: np.ndarray) -> TestTable:
        return TestTable(self.source, self.frequency_hz[mask], self.amplitude_mm[mask],
                         self.stiffness_n_per_mm[mask], self.loss_angle_deg[mask],
                         None if self.preload_n is None else self.preload_n[mask],
                         self.rows[mask], tuple(np.asarray(self.row_sources, object)[mask]))

    def to_csv(self) -> str:
        cols = list(TABLE_COLUMNS) + (["preload_n"] if self.preload_n is not None else [])
        out = [", ".join(cols)]
        for i in range(len(self)):
            vals = [self.frequency_hz[i], self.amplitude_mm[i], self.stiffness_n_per_mm[i],
                    self.loss_angle_deg[i]]
            if self.preload_n is not None:
                vals.append(self.preload_n[i])
            out.append(", ".join(f"{v:.8g}" for v in vals))
        return "\n".join(out) + "\n"


@dataclass(frozen=True, eq=False)
class SineTest:
    """One sine-test time history: ``time_s`` [s], ``displacement_mm`` [mm], ``force_n`` [N]."""

    source: str
    time_s: np.ndarray
    displacement_mm: np.ndarray
    force_n: np.ndarray


def _text(buf: bytes | str, source: str) -> str:
    if isinstance(buf, str):
        return buf
    try:
        return buf.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise FileFormatError(f"{source}: not a text (UTF-8) CSV file") from None


def _norm(name: str) -> str:
    return name.strip().strip('"').strip().lower().replace(" ", "_")


def _read_csv(buf: bytes | str, source: str, required: tuple[str, ...],
              optional: tuple[str, ...] = ()) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Columns by name as float arrays and the 1-based line number of each data row."""
    text = _text(buf, source)
    lines = text.splitlines()
    header_at = None
    for i, line in enumerate(lines):
        if line.strip() and not line.lstrip().startswith("#"):
            header_at = i
            break
    if header_at is None:
        raise FileFormatError(f"{source}: empty file (expected a header with columns "
                              f"{', '.join(required)})")
    dialect = csv.excel
    try:
        dialect = csv.Sniffer().sniff(lines[header_at], delimiters=",;\t")
    except csv.Error:
        pass
    header = [_norm(h) for h in next(csv.reader([lines[header_at]], dialect))]
    missing = [c for c in required if c not in header]
    if missing:
        raise FileFormatError(
            f"{source}: line {header_at + 1}: missing column(s) {', '.join(missing)} (header has "
            f"{', '.join(header) or 'nothing'}; expected {', '.join(required)}"
            f"{', optional ' + ', '.join(optional) if optional else ''})")
    unknown = [h for h in header if h and h not in required and h not in optional]
    if unknown:
        raise FileFormatError(f"{source}: line {header_at + 1}: unknown column(s) "
                              f"{', '.join(unknown)} (expected {', '.join(required + optional)})")
    idx = {c: header.index(c) for c in required + optional if c in header}
    cols: dict[str, list[float]] = {c: [] for c in idx}
    rows: list[int] = []
    reader = csv.reader(io.StringIO("\n".join(lines[header_at + 1:])), dialect)
    for j, rec in enumerate(reader):
        lineno = header_at + 2 + j
        if not rec or all(not v.strip() for v in rec) or rec[0].lstrip().startswith("#"):
            continue
        if len(rec) != len(header):
            raise FileFormatError(f"{source}: row {lineno}: {len(rec)} values, but the header "
                                  f"has {len(header)} columns")
        for c, k in idx.items():
            raw = rec[k].strip()
            try:
                v = float(raw)
            except ValueError:
                raise FileFormatError(
                    f"{source}: row {lineno}, column {c}: {raw!r} is not a number") from None
            if not math.isfinite(v):
                raise FileFormatError(
                    f"{source}: row {lineno}, column {c}: {raw!r} is not a finite number")
            cols[c].append(v)
        rows.append(lineno)
    if not rows:
        raise FileFormatError(f"{source}: no data rows after the header")
    return {c: np.array(v, float) for c, v in cols.items()}, np.array(rows, int)


def parse_test_table(buf: bytes | str, *, source: str) -> TestTable:
    """Parse and check a dynamic-stiffness test table (see the module docstring).

    Raises
    ------
    FileFormatError
        Missing or unknown columns, non-numeric or non-finite values, frequency or amplitude
        not positive, stiffness not positive, loss angle outside (−90°, 90°) — naming the
        file, the row and the column.
    """
    cols, rows = _read_csv(buf, source, TABLE_COLUMNS, OPTIONAL_COLUMNS)
    checks = [("frequency_hz", lambda v: v > 0, "must be positive [Hz]"),
              ("amplitude_mm", lambda v: v > 0, "must be positive [mm] (the peak amplitude)"),
              ("stiffness_n_per_mm", lambda v: v > 0,
               "must be positive [N/mm] (the dynamic stiffness magnitude |K*|)"),
              ("loss_angle_deg", lambda v: (v > -90.0) & (v < 90.0),
               "must lie in (-90, 90) degrees (arg K*)")]
    for c, ok, what in checks:
        bad = np.flatnonzero(~ok(cols[c]))
        if bad.size:
            i = int(bad[0])
            raise FileFormatError(f"{source}: row {rows[i]}, column {c}: {cols[c][i]:g} {what}")
    return TestTable(source, cols["frequency_hz"], cols["amplitude_mm"],
                     cols["stiffness_n_per_mm"], cols["loss_angle_deg"], cols.get("preload_n"),
                     rows, (source,) * len(rows))


def parse_sine_test(buf: bytes | str, *, source: str) -> SineTest:
    """Parse a sine-test time history (``time_s, displacement_mm, force_n``)."""
    cols, rows = _read_csv(buf, source, SINE_COLUMNS)
    t = cols["time_s"]
    if t.size < 16:
        raise FileFormatError(f"{source}: only {t.size} samples; a sine test needs whole cycles "
                              "of a few dozen samples each")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise FileFormatError(f"{source}: row {rows[i]}, column time_s: {t[i]:g} does not "
                              f"increase (previous {t[i - 1]:g})")
    if np.max(np.abs(dt - np.median(dt))) > 0.01 * np.median(dt):
        i = int(np.argmax(np.abs(dt - np.median(dt)))) + 1
        raise FileFormatError(f"{source}: row {rows[i]}, column time_s: the sampling is not "
                              f"uniform (step {dt[i - 1]:g} s, median {np.median(dt):g} s)")
    return SineTest(source, t, cols["displacement_mm"], cols["force_n"])


def parse_mount_test(buf: bytes | str, *, source: str) -> TestTable | SineTest:
    """A test table or a sine test, told apart by the header."""
    text = _text(buf, source)
    head = next((ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")),
                "")
    names = {_norm(h) for h in head.replace(";", ",").replace("\t", ",").split(",")}
    if "time_s" in names:
        return parse_sine_test(text, source=source)
    return parse_test_table(text, source=source)


def _harmonic_fit(t: np.ndarray, y: np.ndarray, w: float) -> tuple[complex, float, float]:
    """Least-squares ``y ≈ m + a cos ωt + b sin ωt``: (complex amplitude b + i a in the sine
    convention ``Im((b + ia) e^{iωt})``, mean m, rms residual)."""
    A = np.column_stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ coef
    return complex(coef[2], coef[1]), float(coef[0]), float(np.sqrt(np.mean(res * res)))


def sine_test_point(test: SineTest, *, settle_fraction: float = 0.25) -> dict:
    """Frequency [Hz], amplitude [mm], |K*| [N/mm], δ [deg] and mean force [N] of a sine test.

    The excitation frequency is the displacement spectrum's peak, refined by least squares;
    the first ``settle_fraction`` of the record is the transient and is dropped; the analysis
    uses the largest whole number of cycles after it (at least 2), fitting the first harmonic
    of displacement and force over exactly those cycles.
    """
    from scipy.optimize import minimize_scalar

    t = test.time_s - test.time_s[0]
    x = test.displacement_mm - np.mean(test.displacement_mm)
    dt = float(np.median(np.diff(t)))
    n = t.size
    spec = np.abs(np.fft.rfft(x * np.hanning(n)))
    spec[0] = 0.0
    kpk = int(np.argmax(spec))
    if kpk == 0 or spec[kpk] == 0.0:
        raise InputError(f"{test.source}: column displacement_mm: no sine excitation found")
    f0 = kpk / (n * dt)
    df = 1.0 / (n * dt)

    def cost(f):
        return _harmonic_fit(t, x, 2 * np.pi * f)[2]

    f = float(minimize_scalar(cost, bounds=(max(f0 - df, 0.5 * f0), f0 + df),
                              method="bounded", options={"xatol": 1e-9 * f0}).x)
    t0 = settle_fraction * t[-1]
    cycles = int(math.floor((t[-1] - t0) * f))
    if cycles < 2:
        raise InputError(f"{test.source}: column time_s: only {cycles} whole cycle(s) of "
                         f"{f:.4g} Hz after the transient (the first {settle_fraction:.0%}); a "
                         "sine test needs at least 2")
    sel = t >= t[-1] - cycles / f - 0.5 * dt
    w = 2 * np.pi * f
    X, _, xres = _harmonic_fit(t[sel], test.displacement_mm[sel], w)
    F, Fm, _ = _harmonic_fit(t[sel], test.force_n[sel], w)
    if xres > 0.2 * abs(X):
        raise InputError(f"{test.source}: column displacement_mm: not a sine (first-harmonic "
                         f"residual {xres:.3g} mm against amplitude {abs(X):.3g} mm)")
    K = F / X
    return {"frequency_hz": f, "amplitude_mm": abs(X), "stiffness_n_per_mm": abs(K),
            "loss_angle_deg": math.degrees(math.atan2(K.imag, K.real)), "preload_n": Fm,
            "cycles": cycles, "source": test.source}


def table_from_points(points: list[dict], *, source: str) -> TestTable:
    """A :class:`TestTable` of sine-test points (:func:`sine_test_point`), rows numbered by file."""
    if not points:
        raise InputError(f"{source}: no test points")
    g = {k: np.array([p[k] for p in points], float) for k in
         ("frequency_hz", "amplitude_mm", "stiffness_n_per_mm", "loss_angle_deg", "preload_n")}
    table = TestTable(source, g["frequency_hz"], g["amplitude_mm"], g["stiffness_n_per_mm"],
                      g["loss_angle_deg"], g["preload_n"], np.arange(1, len(points) + 1),
                      tuple(p.get("source", source) for p in points))
    bad = np.flatnonzero(~((table.loss_angle_deg > -90) & (table.loss_angle_deg < 90)
                           & (table.stiffness_n_per_mm > 0)))
    if bad.size:
        i = int(bad[0])
        raise FileFormatError(f"{table.row_sources[i]}: column force_n: |K*| "
                              f"{table.stiffness_n_per_mm[i]:g} N/mm, loss angle "
                              f"{table.loss_angle_deg[i]:g}° is not a dissipating mount")
    return table


def table_from_files(files: list[tuple[str, bytes | str]], *,
                          preload_n: float | None = None) -> TestTable:
    """One :class:`TestTable` from uploaded or read files ``[(name, content), …]``: either one
    test table, or one or more sine-test time histories (one test point each).

    ``preload_n`` [N] selects the rows of one preload (within 2 % or 1 N) when the data hold
    several.
    """
    if not files:
        raise InputError("no bushing test files given")
    parsed = [parse_mount_test(buf, source=name) for name, buf in files]
    tables = [p for p in parsed if isinstance(p, TestTable)]
    sines = [p for p in parsed if isinstance(p, SineTest)]
    if tables and (sines or len(tables) > 1):
        names = ", ".join(p.source for p in parsed)
        raise InputError(f"give either one test table or sine-test time histories, not "
                         f"{len(tables)} table(s) and {len(sines)} sine test(s) ({names})")
    if tables:
        table = tables[0]
    else:
        label = sines[0].source if len(sines) == 1 else f"{len(sines)} sine tests"
        table = table_from_points([sine_test_point(s) for s in sines], source=label)
    if preload_n is not None:
        if table.preload_n is None:
            raise InputError(f"{table.source}: column preload_n: the data have no preload column "
                             f"to select {preload_n:g} N from")
        sel = np.abs(table.preload_n - preload_n) <= max(1.0, 0.02 * abs(preload_n))
        if not sel.any():
            vals = ", ".join(f"{v:g}" for v in np.unique(np.round(table.preload_n, 3))[:8])
            raise InputError(f"{table.source}: column preload_n: no rows at {preload_n:g} N "
                             f"(preloads: {vals} N)")
        table = table.subset(sel)
    return table
