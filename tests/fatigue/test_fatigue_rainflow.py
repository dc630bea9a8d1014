"""Rainflow counting: the ASTM E1049-85 example, the ``rainflow`` package as reference,
invariants (hypothesis), the gate, the repeating-history rule and degenerate input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import rainflow as rf
from hypothesis import given, settings
from hypothesis import strategies as st

from vmast.errors import InputError
from vmast.fatigue import RainflowResult, rainflow, rainflow_matrix, range_histogram, reversals
from vmast.io import Channel

ASTM = [-2, 1, -3, 5, -1, 3, -4, 4, -2]

ints = st.lists(st.integers(-50, 50), min_size=3, max_size=60)
# rounded so that no two slopes multiply to an underflow: the package tests the sign of a
# slope by a product (see test_tiny_slopes_are_reversals)
floats = st.lists(st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False).map(
    lambda v: round(v, 9)), min_size=3, max_size=80)
histories = st.one_of(ints, floats)


def _not_constant(x) -> bool:
    return len(set(x)) > 1


def _multiset(r: RainflowResult) -> list[tuple[float, float, float]]:
    return sorted(zip(r.range.tolist(), r.mean.tolist(), r.count.tolist(), strict=True))


# --- the standard's example ---------------------------------------------------------

def test_astm_example_half_cycles():
    r = rainflow(ASTM)
    assert r.sorted_counts() == [(3.0, 0.5), (4.0, 1.5), (6.0, 0.5), (8.0, 1.0), (9.0, 0.5)]
    assert r.total_count == 4.0
    assert r.max_range == 9.0
    assert r.residue == "half" and r.gate == 0.0 and r.n_samples == 9


def test_astm_example_cycles_identical_to_package_with_indices():
    ours = rainflow(ASTM).cycles()
    ref = [tuple(float(v) for v in c) for c in rf.extract_cycles(ASTM)]
    assert ours == ref


def test_astm_example_repeating_history():
    r = rainflow(ASTM, residue="repeat")
    assert r.sorted_counts() == [(3.0, 1.0), (4.0, 1.0), (7.0, 1.0), (9.0, 1.0)]
    assert np.all(r.count == 1.0)
    # the 9-range cycle is bounded by the peak 5 (index 3) and the valley -4 (index 6)
    big = int(np.argmax(r.range))
    assert {int(r.start[big]), int(r.end[big])} == {3, 6}


def test_result_is_frozen():
    r = rainflow(ASTM)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.residue = "repeat"  # type: ignore[misc]


def test_reversals_of_example_and_plateau_convention():
    idx, val = reversals(ASTM)
    assert idx.tolist() == list(range(9)) and val.tolist() == [float(v) for v in ASTM]
    # monotone runs collapse; a plateau is reported at its last sample (as the package does)
    idx, val = reversals([0, 1, 2, 2, 2, 1, 0, 3])
    assert val.tolist() == [0.0, 2.0, 0.0, 3.0]
    assert idx.tolist() == [0, 4, 6, 7]
    assert idx.tolist() == [i for i, _ in rf.reversals([0, 1, 2, 2, 2, 1, 0, 3])]


# --- against the reference package on random data -------------------------------------

@settings(max_examples=300, deadline=None)
@given(histories)
def test_identical_to_rainflow_package(x):
    if not _not_constant(x):
        return  # constant: the package reports a zero-range half cycle, we report none
    ours = rainflow(x).cycles()
    ref = [tuple(float(v) for v in c) for c in rf.extract_cycles(x)]
    assert ours == ref


def test_identical_to_rainflow_package_long_random_walk():
    rng = np.random.default_rng(7)
    x = np.round(rng.standard_normal(20_000).cumsum(), 1)  # many ties and plateaus
    ours = rainflow(x).cycles()
    ref = [tuple(float(v) for v in c) for c in rf.extract_cycles(x.tolist())]
    assert ours == ref
    assert rainflow(x).sorted_counts() == [(float(a), float(b)) for a, b in rf.count_cycles(x)]


def test_tiny_slopes_are_reversals():
    # the package multiplies slopes (1.6e-187**2 underflows to 0) and misses this peak
    x = [0.0, 1.6e-187, 0.0]
    assert rainflow(x).cycles() == [(1.6e-187, 0.8e-187, 0.5, 0, 1),
                                    (1.6e-187, 0.8e-187, 0.5, 1, 2)]


# --- invariants --------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(histories, st.sampled_from(["half", "repeat"]))
def test_total_count_and_largest_range(x, residue):
    r = rainflow(x, residue=residue)
    if not _not_constant(x):
        assert len(r) == 0
        return
    assert r.max_range == max(x) - min(x)
    n_rev = len(reversals(x)[0])
    if residue == "half":
        assert r.total_count == pytest.approx((n_rev - 1) / 2, abs=0)
    else:
        assert np.all(r.count == 1.0)
        assert r.range.min() > 0.0


@settings(max_examples=150, deadline=None)
@given(histories, st.integers(-6, 6), st.sampled_from(["half", "repeat"]))
def test_scaling_scales_ranges_and_keeps_counts(x, e, residue):
    c = 2.0 ** e  # exact in binary floating point, so every comparison is unchanged
    a = rainflow(x, residue=residue)
    b = rainflow(np.asarray(x, float) * c, residue=residue)
    np.testing.assert_array_equal(b.range, a.range * c)
    np.testing.assert_array_equal(b.mean, a.mean * c)
    np.testing.assert_array_equal(b.count, a.count)


@settings(max_examples=150, deadline=None)
@given(ints, st.integers(-1000, 1000), st.sampled_from(["half", "repeat"]))
def test_offset_changes_only_means(x, c, residue):
    a = rainflow(x, residue=residue)
    b = rainflow(np.asarray(x, float) + c, residue=residue)
    if residue == "repeat":
        # the loop starts at the extreme of greatest magnitude, which an offset can move:
        # same cycles, possibly counted in another order
        shifted = RainflowResult(a.range, a.mean + c, a.count, a.start, a.end)
        assert _multiset(b) == _multiset(shifted)
        return
    np.testing.assert_array_equal(b.range, a.range)
    np.testing.assert_array_equal(b.count, a.count)
    np.testing.assert_array_equal(b.mean, a.mean + c)


@settings(max_examples=150, deadline=None)
@given(histories, st.integers(2, 4), st.sampled_from(["half", "repeat"]))
def test_repeating_every_sample_changes_nothing(x, m, residue):
    a = rainflow(x, residue=residue)
    b = rainflow(np.repeat(np.asarray(x, float), m), residue=residue)
    np.testing.assert_array_equal(b.range, a.range)
    np.testing.assert_array_equal(b.mean, a.mean)
    np.testing.assert_array_equal(b.count, a.count)


@settings(max_examples=150, deadline=None)
@given(histories)
def test_negating_keeps_ranges_and_negates_means(x):
    a = rainflow(x)
    b = rainflow(-np.asarray(x, float))
    np.testing.assert_array_equal(b.range, a.range)
    np.testing.assert_array_equal(b.mean, -a.mean)
    np.testing.assert_array_equal(b.count, a.count)


# --- repeating history (§5.4.5) ------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(histories, st.integers(0, 200), st.one_of(st.just(0.0), st.floats(0.0, 60.0)))
def test_repeat_does_not_depend_on_where_the_period_starts(x, shift, gate):
    # a repeating history rotated by any number of samples is the same history
    a = rainflow(x, residue="repeat", gate=gate)
    b = rainflow(np.roll(np.asarray(x, float), shift % len(x)), residue="repeat", gate=gate)
    assert _multiset(a) == _multiset(b)


@settings(max_examples=200, deadline=None)
@given(histories)
def test_repeat_equals_package_on_the_closed_history(x):
    # §5.4.4 on the history rotated to its largest |extreme| and closed on it counts the
    # same ranges; its half cycles pair up into the full cycles of §5.4.5
    arr = np.asarray(x, float)
    if not _not_constant(x):
        assert len(rainflow(arr, residue="repeat")) == 0
        return
    k = int(np.argmax(np.abs(arr)))
    closed = np.concatenate([arr[k:], arr[:k], arr[k:k + 1]]).tolist()
    ref = [(float(r), float(c)) for r, c in rf.count_cycles(closed)]
    assert rainflow(arr, residue="repeat").sorted_counts() == ref


# --- gate ------------------------------------------------------------------------------

def test_gate_removes_small_excursion():
    x = [0.0, 5.0, 4.0, 6.0, 0.0]
    assert rainflow(x).sorted_counts() == [(1.0, 1.0), (6.0, 1.0)]
    assert rainflow(x, gate=2.0).sorted_counts() == [(6.0, 1.0)]
    # a range equal to the gate is kept
    assert rainflow(x, gate=1.0).sorted_counts() == rainflow(x).sorted_counts()


def test_gate_at_the_start_keeps_every_excursion_above_it():
    x = [0.0, 0.5, -0.8, 0.9, -3.0]
    idx, val = reversals(x, gate=1.0)
    assert val.tolist() == [0.5, -0.8, 0.9, -3.0]
    r = rainflow(x, gate=1.0)
    assert sorted(r.range.tolist()) == pytest.approx([1.3, 1.7, 3.9])


def test_gate_larger_than_the_history_leaves_nothing():
    assert len(rainflow(ASTM, gate=9.5)) == 0
    assert len(rainflow(ASTM, gate=9.0)) > 0


@settings(max_examples=200, deadline=None)
@given(histories, st.floats(0.0, 500.0), st.sampled_from(["half", "repeat"]))
def test_gate_properties(x, g, residue):
    r = rainflow(x, residue=residue, gate=g)
    if len(r):
        assert r.range.min() >= g
    span = max(x) - min(x)
    if 0 < span and g <= span:
        assert r.max_range == span
    elif g > span:
        assert len(r) == 0
    # gating cannot add cycles or damage
    r0 = rainflow(x, residue=residue)
    assert r.total_count <= r0.total_count
    assert float(np.sum(r.count * r.range**2)) <= float(np.sum(r0.count * r0.range**2)) * (1 + 1e-12)


@settings(max_examples=100, deadline=None)
@given(histories)
def test_gate_zero_is_no_gate(x):
    assert rainflow(x, gate=0.0).cycles() == rainflow(x).cycles()


# --- degenerate input ---------------------------------------------------------------------

@pytest.mark.parametrize("x", [[], [1.5], [2.0, 2.0], [3.0, 3.0, 3.0, 3.0]])
@pytest.mark.parametrize("residue", ["half", "repeat"])
def test_short_and_constant_histories_have_no_cycles(x, residue):
    r = rainflow(x, residue=residue)
    assert len(r) == 0 and r.total_count == 0.0 and r.max_range == 0.0
    assert r.range.dtype == np.float64 and r.start.dtype == np.int64


def test_two_samples_are_one_half_cycle():
    r = rainflow([1.0, 4.0])
    assert r.cycles() == [(3.0, 2.5, 0.5, 0, 1)]
    assert len(rainflow([1.0, 4.0], residue="repeat")) == 1


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_samples_are_an_error_naming_the_index(bad):
    with pytest.raises(InputError, match=r"index 2"):
        rainflow([0.0, 1.0, bad, 2.0])


def test_non_finite_channel_error_names_the_channel():
    ch = Channel(name="F_A_z", units="N", dt=0.01, data=[0.0, np.nan, 1.0],
                 meta={"source": "loads.rsp"})
    with pytest.raises(InputError, match=r"loads.rsp: channel 'F_A_z'.*index 1"):
        rainflow(ch)


def test_channel_input_counts_its_data():
    ch = Channel(name="x", units="N", dt=0.01, data=ASTM)
    assert rainflow(ch).cycles() == rainflow(ASTM).cycles()


@pytest.mark.parametrize("kwargs, match", [
    ({"residue": "full"}, "residue"),
    ({"gate": -1.0}, "gate"),
    ({"gate": float("nan")}, "gate"),
    ({"gate": "big"}, "gate"),
])
def test_bad_options(kwargs, match):
    with pytest.raises(InputError, match=match):
        rainflow(ASTM, **kwargs)


def test_two_dimensional_input_is_an_error():
    with pytest.raises(InputError, match=r"1-D.*\(4, 2\)"):
        rainflow(np.zeros((4, 2)))


def test_text_input_is_an_error():
    with pytest.raises(InputError, match="numbers"):
        rainflow(["a", "b", "c"])


# --- binning --------------------------------------------------------------------------------

def test_rainflow_matrix_of_example():
    r = rainflow(ASTM)
    m = rainflow_matrix(r, range_bins=[0, 5, 10], mean_bins=[-2, 0, 2])
    # range < 5: 3 (mean -0.5, ½), 4 (-1, ½), 4 (1, 1); range >= 5: 8, 9, 8, 6 (½ each, means >= 0)
    np.testing.assert_array_equal(m.counts, [[1.0, 1.0], [0.0, 2.0]])
    assert m.counts.sum() == r.total_count
    d = m.to_dict()
    assert d["range_edges"] == [0.0, 5.0, 10.0] and len(d["counts"]) == 2


def test_rainflow_matrix_default_bins_cover_all_cycles():
    rng = np.random.default_rng(3)
    r = rainflow(rng.standard_normal(5000))
    m = rainflow_matrix(r, range_bins=20, mean_bins=10)
    assert m.counts.shape == (20, 10)
    assert m.counts.sum() == pytest.approx(r.total_count)
    assert m.range_edges[0] == 0.0 and m.range_edges[-1] == r.max_range


def test_rainflow_matrix_bad_bins():
    with pytest.raises(InputError, match="range_bins"):
        rainflow_matrix(rainflow(ASTM), range_bins=0)
    with pytest.raises(InputError, match="mean_bins"):
        rainflow_matrix(rainflow(ASTM), mean_bins=[1.0, 0.0])


def test_range_histogram():
    h = range_histogram(rainflow(ASTM), [0, 3.5, 6.5, 10])
    np.testing.assert_array_equal(h, [0.5, 2.0, 1.5])
    # three equal bins [0, 3) [3, 6) [6, 9]: none | 3 (½), 4 (½), 4 (1) | 6, 8, 8, 9 (½ each)
    np.testing.assert_array_equal(range_histogram(rainflow(ASTM), 3), [0.0, 2.0, 2.0])


@settings(max_examples=200, deadline=None)
@given(histories, st.floats(0.0, 300.0))
def test_gated_reversals_alternate_and_differ_by_the_gate(x, g):
    idx, val = reversals(x, gate=g)
    all_idx, _ = reversals(x)
    assert set(idx.tolist()) <= set(all_idx.tolist()) and np.all(np.diff(idx) > 0)
    d = np.diff(val)
    assert np.all(np.abs(d) >= g)
    assert np.all(d[1:] * d[:-1] < 0)  # peaks and valleys alternate
    np.testing.assert_array_equal(val, np.asarray(x, float)[idx])
