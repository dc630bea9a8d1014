"""Every parameter of the public fatigue functions is documented (house style)."""

from __future__ import annotations

import inspect
import re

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
