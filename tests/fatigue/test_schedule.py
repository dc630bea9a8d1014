"""Duty-cycle schedules: schedule damage, damage-equivalent load, shares, combine rules and
bad schedules (``vmast.fatigue.schedule``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rainflow as rf

from vmast.errors import ConfigError, InputError
from vmast.fatigue import (
    FatigueSettings,
    Schedule,
    ScheduleResult,
    damage_equivalent_load,
    load_schedule,
    pseudo_damage,
    schedule_damage,
    schedule_ratios,
)
from vmast.io import Channel, ChannelSet

ISSUE_TOML = '''\
name = "PG durability 150k km"
equivalent_cycles = 1.0e6        # N_eq of the damage-equivalent load (default 1e6)

[[events]]
event = "lap_cpg010"             # event name (CLI: the <event> of <event>_loads.rsp; service: event name or id)
repeats = 1200.0                 # > 0, may be fractional

[[events]]
event = "lap_cpg03a"
repeats = 300.0
'''


def sine_cycles(range_: float, n: int, *, per_cycle: int = 16, mean: float = 0.0) -> np.ndarray:
    """``n`` full cycles of a cosine of range ``range_`` sampled ``per_cycle`` times a cycle,
    starting and ending on a peak (the phase table repeats exactly, no drift)."""
    one = np.cos(2.0 * np.pi * np.arange(per_cycle) / per_cycle)
    one[0], one[per_cycle // 2] = 1.0, -1.0
    x = np.concatenate([np.tile(one, n), [1.0]])
    return mean + 0.5 * range_ * x


def loads(name: str, **channels: tuple[str, np.ndarray]) -> ChannelSet:
    return ChannelSet([Channel(k, u, 1 / 512, x, meta={"source": f"{name}_loads.rsp"})
                       for k, (u, x) in channels.items()], name=f"{name}_loads.rsp")


def schedule(events: dict[str, float], **kw) -> Schedule:
    return load_schedule({"name": "test", "events": [{"event": e, "repeats": r}
                                                       for e, r in events.items()], **kw})


# --- constant-amplitude check (the acceptance numbers) -------------------------------------

@pytest.mark.parametrize("k", [3.0, 5.0, 7.5])
@pytest.mark.parametrize("ref", [1.0, 250.0])
def test_constant_amplitude_sine_in_two_events(k, ref):
    S, n, r1, r2, n_eq = 1800.0, 40, 1200.0, 300.5, 1.0e6
    ev = {"ev1": loads("ev1", F_A_z=("N", sine_cycles(S, n))),
          "ev2": loads("ev2", F_A_z=("N", sine_cycles(S, n, mean=-500.0, per_cycle=10)))}
    res = schedule_damage(ev, schedule({"ev1": r1, "ev2": r2}),
                          FatigueSettings(k=k, ref=ref))
    ch = res["F_A_z"]
    d_exact = (r1 + r2) * n * (S / ref) ** k
    assert ch.damage == pytest.approx(d_exact, rel=1e-12)
    assert ch.equivalent_load == pytest.approx(S * ((r1 + r2) * n / n_eq) ** (1 / k), rel=1e-9)
    assert ch.shares["ev1"] == pytest.approx(100 * r1 / (r1 + r2), rel=1e-12)
    assert ch.shares["ev2"] == pytest.approx(100 * r2 / (r1 + r2), rel=1e-12)
    assert ch.event_damage["ev1"] == pytest.approx(n * (S / ref) ** k, rel=1e-12)
    assert ch.units == "N" and ch.interaction == 0.0
    d = res.to_dict()
    assert d["channels"]["F_A_z"]["del"] == ch.equivalent_load
    assert d["channels"]["F_A_z"]["units"] == "N"
    assert d["settings"] == {"k": k, "ref": ref, "measure": "range", "residue": "half",
                             "gate": 0.0}
    assert d["schedule"]["events"] == [{"event": "ev1", "repeats": r1},
                                       {"event": "ev2", "repeats": r2}]


def test_amplitude_measure_gives_an_amplitude_del():
    S, n = 300.0, 25
    ev = {"a": loads("a", F=("N", sine_cycles(S, n)))}
    res = schedule_damage(ev, schedule({"a": 4.0}, equivalent_cycles=1000.0),
                          {"k": 4.0, "measure": "amplitude"})
    assert res["F"].damage == pytest.approx(4 * n * (S / 2) ** 4, rel=1e-12)
    assert res["F"].equivalent_load == pytest.approx(S / 2 * (4 * n / 1000.0) ** 0.25, rel=1e-9)


def test_del_is_the_constant_range_doing_the_same_damage():
    """N_eq cycles of range DEL, counted by rainflow, give back the schedule damage."""
    rng = np.random.default_rng(3)
    ev = {"a": loads("a", F=("N", rng.normal(size=3000) * 400)),
          "b": loads("b", F=("N", rng.normal(size=2000) * 900))}
    s = FatigueSettings(k=5.0, ref=100.0)
    res = schedule_damage(ev, schedule({"a": 7.0, "b": 2.5}, equivalent_cycles=64.0), s)
    dl = res["F"].equivalent_load
    back = pseudo_damage(sine_cycles(dl, 64), k=5.0, ref=100.0)
    assert back == pytest.approx(res["F"].damage, rel=1e-12)
    assert res["F"].damage == pytest.approx(
        7.0 * pseudo_damage(ev["a"]["F"], k=5, ref=100) + 2.5 * pseudo_damage(ev["b"]["F"], k=5,
                                                                              ref=100), rel=1e-13)
    assert sum(res["F"].shares.values()) == pytest.approx(100.0, rel=1e-12)


def test_damage_equivalent_load_formula_and_errors():
    assert damage_equivalent_load(0.0, k=5) == 0.0
    assert damage_equivalent_load(32.0 * 1e6, k=5, ref=10.0) == pytest.approx(20.0, rel=1e-14)
    # huge pseudo-damage of kN forces with ref = 1 N stays exact
    assert damage_equivalent_load(1e300, k=10, equivalent_cycles=1e6) == pytest.approx(
        10 ** 29.4, rel=1e-12)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(InputError, match="damage must be finite"):
            damage_equivalent_load(bad, k=5)
    with pytest.raises(InputError, match="equivalent_cycles"):
        damage_equivalent_load(1.0, k=5, equivalent_cycles=0)
    with pytest.raises(ConfigError, match="k"):
        damage_equivalent_load(1.0, k=-1)


# --- combine = "concatenate" ---------------------------------------------------------------

def _literal(events: dict[str, np.ndarray], reps: dict[str, int]) -> np.ndarray:
    return np.concatenate([np.tile(events[e], reps[e]) for e in reps])


def _package_damage(x: np.ndarray, k: float) -> float:
    """Pseudo-damage by the independent ``rainflow`` package (ASTM §5.4.4, half residue)."""
    return sum(c * r ** k for r, c in rf.count_cycles(x))


@pytest.mark.parametrize("seed", range(12))
def test_concatenate_equals_the_literally_joined_history(seed):
    rng = np.random.default_rng(seed)
    names = ["a", "b", "c"][: 1 + seed % 3]
    raw = {e: np.round(rng.normal(size=int(rng.integers(5, 60))) * 40.0, 1) for e in names}
    reps = {e: int(rng.integers(1, 6)) for e in names}
    ev = {e: loads(e, F=("N", x)) for e, x in raw.items()}
    literal = _literal(raw, reps)
    for residue in ("half", "repeat"):
        for gate in (0.0, 15.0):
            s = FatigueSettings(k=4.0, ref=10.0, residue=residue, gate=gate)
            res = schedule_damage(ev, schedule(reps, combine="concatenate"), s)
            want = pseudo_damage(literal, **s.to_dict())
            assert res["F"].damage == pytest.approx(want, rel=1e-9), (residue, gate)
            summed = sum(reps[e] * pseudo_damage(raw[e], **s.to_dict()) for e in names)
            assert res["F"].interaction == pytest.approx(want - summed, rel=1e-9, abs=1e-9 * want)
    # and against the independent package (no gate, half residue)
    res = schedule_damage(ev, schedule(reps, combine="concatenate"), FatigueSettings(k=4.0))
    assert res["F"].damage == pytest.approx(_package_damage(literal, 4.0), rel=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_concatenate_with_plateaus_constants_and_single_samples(seed):
    """Integer-valued histories (plateaus, equal values across the joins), constant events
    and one-sample events: still the count of the literally joined history."""
    rng = np.random.default_rng(100 + seed)
    raw = {"flat": np.full(int(rng.integers(1, 6)), float(rng.integers(-2, 3))),
           "one": np.array([float(rng.integers(-3, 4))]),
           "steps": rng.integers(-3, 4, size=int(rng.integers(2, 15))).astype(float),
           "noise": np.round(rng.normal(size=int(rng.integers(2, 15))), 1)}
    order = list(rng.permutation(list(raw)))
    reps = {e: int(rng.integers(1, 5)) for e in order}
    ev = {e: loads(e, F=("N", raw[e])) for e in order}
    literal = _literal(raw, reps)
    for residue in ("half", "repeat"):
        for gate in (0.0, 1.0):
            s = FatigueSettings(k=3.0, residue=residue, gate=gate)
            res = schedule_damage(ev, schedule(reps, combine="concatenate"), s)
            want = pseudo_damage(literal, **s.to_dict())
            assert res["F"].damage == pytest.approx(want, rel=1e-9, abs=1e-12), (residue, gate)


def test_concatenate_of_sines_differs_from_sum_by_the_cycle_spanning_events():
    """Two events at different means: joined, the biggest cycle spans both."""
    a, b = sine_cycles(100.0, 3, mean=0.0), sine_cycles(100.0, 3, mean=1000.0)
    ev = {"a": loads("a", F=("N", a)), "b": loads("b", F=("N", b))}
    s = FatigueSettings(k=3.0)
    summed = schedule_damage(ev, schedule({"a": 2, "b": 2}), s)["F"]
    joined = schedule_damage(ev, schedule({"a": 2, "b": 2}, combine="concatenate"), s)["F"]
    assert summed.damage == pytest.approx(4 * 3 * 100.0 ** 3, rel=1e-12)
    assert joined.damage == pytest.approx(pseudo_damage(_literal({"a": a, "b": b},
                                                                 {"a": 2, "b": 2}), k=3), rel=1e-12)
    assert joined.damage > summed.damage
    assert joined.shares == summed.shares  # shares are those of r_e * D_e


def test_concatenate_refuses_fractional_repeats():
    with pytest.raises(ConfigError, match=r"events\[1\]\.repeats = 2\.5.*whole numbers"):
        schedule({"a": 1.0, "b": 2.5}, combine="concatenate")


# --- schedule files and bad input ----------------------------------------------------------

def test_the_issue_schedule_is_accepted_verbatim(tmp_path):
    p = tmp_path / "pg.toml"
    p.write_text(ISSUE_TOML, encoding="utf-8")
    for s in (load_schedule(p), load_schedule(text=ISSUE_TOML), load_schedule(None, text=ISSUE_TOML)):
        assert s.name == "PG durability 150k km"
        assert s.equivalent_cycles == 1.0e6 and s.combine == "sum"
        assert s.repeats == {"lap_cpg010": 1200.0, "lap_cpg03a": 300.0}
    assert load_schedule(p).source == str(p)
    assert load_schedule({"name": "x", "events": [{"event": "a", "repeats": 1}]}).total_repeats == 1


@pytest.mark.parametrize("body, match", [
    ('name = "x"\nevents = []\n', r"events = \[\].*at least one event"),
    ('name = "x"\n', r"events: required key is missing"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = 0\n', r"events\[0\]\.repeats = 0.*> 0"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = -3.0\n', r"events\[0\]\.repeats = -3\.0"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = nan\n', r"events\[0\]\.repeats = nan.*finite"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = inf\n', r"events\[0\]\.repeats = inf.*finite"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = true\n', r"events\[0\]\.repeats = True"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = "many"\n', r"events\[0\]\.repeats = 'many'"),
    ('name = "x"\n[[events]]\nevent = "a"\n', r"events\[0\]\.repeats: required key is missing"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = 1\n[[events]]\nevent = "a"\nrepeats = 2\n',
     r"event 'a' is listed twice \(events\[0\] and events\[1\]\)"),
    ('name = "x"\n[[events]]\nevent = ""\nrepeats = 1\n', r"events\[0\]\.event = ''"),
    ('name = "x"\nequivalent_cycles = 0\n[[events]]\nevent = "a"\nrepeats = 1\n',
     r"equivalent_cycles = 0.*> 0"),
    ('name = "x"\ncombine = "max"\n[[events]]\nevent = "a"\nrepeats = 1\n', r"combine = 'max'"),
    ('name = "x"\nrepeat = 3\n[[events]]\nevent = "a"\nrepeats = 1\n', r"repeat = 3: unknown key"),
    ('name = "x"\n[[events]]\nevent = "a"\nrepeats = 1\nweight = 2\n',
     r"events\[0\]\.weight = 2: unknown key"),
    ('name = "x\n', r"not valid TOML"),
])
def test_bad_schedules_name_the_key_and_value(tmp_path, body, match):
    p = tmp_path / "bad.toml"
    p.write_text(body, encoding="utf-8")
    with pytest.raises(ConfigError, match=match) as e:
        load_schedule(p)
    assert str(p) in str(e.value)


def test_missing_file():
    with pytest.raises(ConfigError, match="nope.toml: schedule file not found"):
        load_schedule("nope.toml")


def test_an_event_without_loads_is_refused():
    ev = {"a": loads("a", F=("N", sine_cycles(1.0, 2)))}
    with pytest.raises(InputError, match=r"events\[1\]\.event = 'b' has no loads; loads are "
                                         r"given for 'a'"):
        schedule_damage(ev, schedule({"a": 1, "b": 2}), FatigueSettings())


def test_channels_missing_or_in_other_units_are_refused():
    x = sine_cycles(10.0, 2)
    ev = {"a": loads("a", F=("N", x), M=("N*mm", x)), "b": loads("b", F=("kN", x))}
    s = schedule({"a": 1, "b": 2})
    with pytest.raises(InputError, match=r"b_loads.rsp: no channel 'M' \(event 'b'"):
        schedule_damage(ev, s)
    with pytest.raises(InputError, match=r"channel 'F' is in 'kN' in event 'b' but in 'N'"):
        schedule_damage(ev, s, channels=["F"])
    with pytest.raises(InputError, match=r"no channel 'Q'"):
        schedule_damage({"a": ev["a"]}, schedule({"a": 1}), channels=["Q"])
    bad = x.copy()
    bad[3] = np.nan
    with pytest.raises(InputError, match=r"a_loads.rsp: channel 'F'.*index 3"):
        schedule_damage({"a": loads("a", F=("N", bad))}, schedule({"a": 1}))


def test_channel_selection_and_other_events_ignored():
    x = sine_cycles(10.0, 2)
    ev = {"a": loads("a", F=("N", x), G=("N", 2 * x)), "zzz": loads("zzz", Q=("N", x))}
    res = schedule_damage(ev, schedule({"a": 1}), channels=["G"])
    assert res.names == ["G"]
    assert schedule_damage(ev, schedule({"a": 1})).names == ["F", "G"]


def test_zero_damage_has_no_shares_and_zero_del():
    ev = {"a": loads("a", F=("N", np.zeros(10))), "b": loads("b", F=("N", np.ones(10)))}
    ch = schedule_damage(ev, schedule({"a": 1, "b": 3}))["F"]
    assert ch.damage == 0.0 and ch.equivalent_load == 0.0
    assert ch.shares == {"a": None, "b": None}


def test_overflow_is_a_config_error():
    ev = {"a": loads("a", F=("N", sine_cycles(1e30, 2)))}
    with pytest.raises(ConfigError, match="larger ref"):
        schedule_damage(ev, schedule({"a": 1e300}), FatigueSettings(k=10))


def test_ratios_of_two_designs():
    x = sine_cycles(100.0, 5)
    base = {"a": loads("a", F=("N", x)), "b": loads("b", F=("N", x))}
    soft = {"a": loads("a", F=("N", 0.5 * x)), "b": loads("b", F=("N", 0.8 * x))}
    s, sch = FatigueSettings(k=5.0), schedule({"a": 10, "b": 30})
    rb, rs = schedule_damage(base, sch, s), schedule_damage(soft, sch, s)
    r = schedule_ratios(rs, rb)
    want_d = (10 * 0.5 ** 5 + 30 * 0.8 ** 5) / 40
    assert r["F"]["damage"] == pytest.approx(want_d, rel=1e-12)
    assert r["F"]["del"] == pytest.approx(want_d ** 0.2, rel=1e-12)
    assert schedule_ratios(rs.to_dict(), rb.to_dict()) == r
    with pytest.raises(InputError, match="different fatigue settings"):
        schedule_ratios(schedule_damage(soft, sch, FatigueSettings(k=3.0)), rb)
    with pytest.raises(InputError, match="different N_eq"):
        schedule_ratios(schedule_damage(soft, schedule({"a": 10, "b": 30},
                                                       equivalent_cycles=1e7), s), rb)


def test_result_is_frozen_and_json_able():
    import json
    res = schedule_damage({"a": loads("a", F=("N", sine_cycles(3.0, 2)))}, schedule({"a": 2}))
    assert isinstance(res, ScheduleResult)
    with pytest.raises(AttributeError):
        res.settings = None  # type: ignore[misc]
    assert json.loads(json.dumps(res.to_dict())) == res.to_dict()
    with pytest.raises(InputError, match="no channel 'X'"):
        res["X"]
