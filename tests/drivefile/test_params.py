"""DriveFileParams: presets, overrides, validation, the example files."""

from __future__ import annotations

from pathlib import Path

import pytest

from vmast.config import dump_toml, load_params, params_for_preset
from vmast.errors import ConfigError


def test_presets_differ_where_documented() -> None:
    t, a = params_for_preset("thesis"), params_for_preset("accurate")
    assert (t.integration, t.euler_integrator, t.velocity_window, t.flex_window,
            t.initial_processing, t.lowpass_hz, t.centripetal_iterations) == (
        "running_mean", "heun", 513, 129, "offset", 50.0, 0)
    assert a.integration == "frequency_domain" and a.restore_dc_rate and a.centripetal_iterations
    assert params_for_preset().preset == "accurate"


def test_file_overrides_preset(tmp_path: Path) -> None:
    f = tmp_path / "p.toml"
    f.write_text('preset = "thesis"\nvelocity_window = 257\nedge_mode = "zero"\n')
    p = load_params(f)
    assert p.preset == "thesis" and p.velocity_window == 257 and p.edge_mode == "zero"
    assert p.flex_window == 129   # untouched keys keep the preset's value
    # the preset argument wins over the file's
    assert load_params(f, preset="accurate").integration == "frequency_domain"


@pytest.mark.parametrize("preset,over", [("thesis", dict(flex_window=65)),
                                         ("accurate", dict(lowpass_hz=0.0))])
def test_round_trip_through_toml(preset: str, over: dict) -> None:
    p = params_for_preset(preset, **over)
    assert load_params(None, text=dump_toml(p)) == p


@pytest.mark.parametrize("key,value,match", [
    ("velocity_window", 512, "odd"),
    ("flex_window", 2, "odd"),
    ("lowpass_hz", -5.0, "positive"),
    ("edge_mode", "mirror", "edge_mode"),
    ("bogus_key", 1, "unknown key"),
    ("preset", "fast", "preset"),
])
def test_bad_values_named(key: str, value: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as ei:
        load_params({key: value}, name="params.toml")
    assert "params.toml" in str(ei.value) and key in str(ei.value)


def test_example_files_are_the_presets(pf24_dir: Path) -> None:
    assert load_params(pf24_dir / "drivefile-params.toml") == params_for_preset("accurate")
    assert load_params(pf24_dir / "drivefile-params-thesis.toml") == params_for_preset("thesis")


def test_missing_file() -> None:
    with pytest.raises(ConfigError, match="not found"):
        load_params("/nonexistent/params.toml")


def test_field_defaults_are_the_accurate_preset() -> None:
    from vmast.config.params import DriveFileParams
    assert DriveFileParams() == params_for_preset("accurate")
    assert DriveFileParams(highpass_hz=0.3) == params_for_preset("accurate", highpass_hz=0.3)
