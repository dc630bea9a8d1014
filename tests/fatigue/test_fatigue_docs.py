"""Every parameter of the public fatigue functions is documented (house style)."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import pytest

import vmast.fatigue as fat

PUBLIC = [getattr(fat, n) for n in fat.__all__ if inspect.isfunction(getattr(fat, n))]


@pytest.mark.parametrize("fn", PUBLIC, ids=lambda f: f.__name__)
def test_parameters_are_documented(fn):
    doc = inspect.getdoc(fn) or ""
    assert "Parameters\n----------" in doc, f"{fn.__name__} has no Parameters section"
    params = doc.split("Parameters\n----------", 1)[1].split("Returns\n-------", 1)[0]
    for name in inspect.signature(fn).parameters:
        assert re.search(rf"^(\w+, )*{name}(, \w+)* :", params, re.M), \
            f"{fn.__name__}: parameter {name!r} is not documented"
    assert "Returns\n-------" in doc, f"{fn.__name__} does not document what it returns"


def test_settings_fields_are_documented():
    doc = inspect.getdoc(fat.FatigueSettings) or ""
    for name in ("k", "ref", "measure", "residue", "gate"):
        assert re.search(rf"^{name} :", doc, re.M), name


def test_two_sample_history_is_one_half_cycle_here_and_in_the_package():
    """docs/fatigue.md: the `rainflow` package (3.3) also returns one half cycle for [0, 1]."""
    import rainflow as pkg

    from vmast.fatigue import rainflow

    ours = rainflow([0.0, 1.0])
    assert list(ours.range) == [1.0] and list(ours.count) == [0.5]
    assert [(r, m, c) for r, m, c, *_ in pkg.extract_cycles([0.0, 1.0])] == [(1.0, 0.5, 0.5)]
    text = (Path(__file__).resolve().parents[2] / "docs" / "fatigue.md").read_text()
    assert "the package finds no cycle" not in text
