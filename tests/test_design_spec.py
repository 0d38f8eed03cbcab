"""H-infinity design files (flexase.synthesis.spec): the shipped files load, bad files fail
with the file, the key and the reason, and a weight is the transfer function it says."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from flexase.errors import DesignSpecError, InputError
from flexase.synthesis.spec import Weight, default_spec_path, load_design_spec

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "models" / "flying_wing_hinf.toml"
CONSTANT = REPO / "models" / "flying_wing_hinf_constant.toml"
PAPER = REPO / "models" / "flying_wing_hinf_paper.toml"

MINIMAL = """
[design]
order = 20
decay_rate_1_s = 0.1

[[measurement]]
name = "v2_mid"
performance = { dc_gain = 1.0, hf_gain = 0.1, corner_rad_s = 0.5 }
noise = 0.01

[[measurement]]
name = "M2_mid"
performance = 5e-4
noise = { dc_gain = 20.0, hf_gain = 2000.0, corner_rad_s = 500.0 }

[[control]]
name = "flap_symmetric_deg"
weight = { dc_gain = 0.1, hf_gain = 2.5, corner_rad_s = 50.0 }

[[control]]
name = "thrust_symmetric_N"
weight = 2.0

[[disturbance]]
gust = "one_minus_cos"
weight = 5.0

[[disturbance]]
control = "flap_symmetric_deg"
weight = 20.0
"""


def write(tmp_path, text: str) -> Path:
    path = tmp_path / "spec.toml"
    path.write_text(text)
    return path


def test_the_shipped_design_files_load():
    spec = load_design_spec(SHIPPED)
    assert [m.name for m in spec.measurements] == ["v2_mid", "v3_mid", "M2_mid", "Psi1_mid"]
    assert [u.name for u in spec.controls] == ["flap_symmetric_deg", "flap_differential_deg",
                                                "thrust_symmetric_N", "thrust_differential_N"]
    assert [d.gust for d in spec.gusts] == ["one_minus_cos", "uniform"]
    assert spec.checks.design_gust.u_g_m_s == 5.0 and spec.checks.robustness_payloads_kg == (150.0, 180.0, 200.0)
    constant = load_design_spec(CONSTANT)
    assert all(m.performance.constant and m.noise.constant for m in constant.measurements)
    assert constant.decay_rate_1_s == 0.0 and math.isinf(constant.band_rad_s)
    assert default_spec_path(REPO / "models" / "flying_wing.toml") == SHIPPED


def test_the_paper_design_file_is_the_papers_problem():
    """Sec. IV.C: the four controls, the two disturbance channels (1 - cos and uniform
    spanwise force) and nothing else, the four mid-span measurements, 20 states."""
    spec = load_design_spec(PAPER)
    assert [m.name for m in spec.measurements] == ["v2_mid", "v3_mid", "M2_mid", "Psi1_mid"]
    assert [u.name for u in spec.controls] == ["flap_symmetric_deg", "flap_differential_deg",
                                                "thrust_symmetric_N", "thrust_differential_N"]
    assert [d.gust for d in spec.disturbances] == ["one_minus_cos", "uniform"]
    assert spec.order == 20
    (outboard,) = spec.combinations
    assert outboard.controls == ("flap_symmetric_deg", "flap_differential_deg") and outboard.coefficients == (1, 1)


def test_a_minimal_file_and_its_defaults(tmp_path):
    spec = load_design_spec(write(tmp_path, MINIMAL))
    assert spec.gamma_margin == 0.1 and spec.reduction_scaling == "weights" and math.isinf(spec.band_rad_s)
    assert spec.disturbances[1].control == "flap_symmetric_deg" and spec.disturbances[1].weight.constant
    assert spec.checks.robustness_payloads_kg == () and spec.combinations == ()


COMBINED = MINIMAL + """
[[control]]
name = "flap_differential_deg"
weight = 0.2

[[combination]]
name = "outboard_flap_deg"
controls = { flap_symmetric_deg = 1.0, flap_differential_deg = 1.0 }
weight = { dc_gain = 1.0, hf_gain = 0.01, corner_rad_s = 1.0 }
"""


def test_a_combination_of_controls(tmp_path):
    (combo,) = load_design_spec(write(tmp_path, COMBINED)).combinations
    assert combo.name == "outboard_flap_deg" and combo.coefficients == (1.0, 1.0)
    assert combo.controls == ("flap_symmetric_deg", "flap_differential_deg")
    assert combo.weight == Weight(1.0, 0.01, 1.0)


@pytest.mark.parametrize("old, new, where, reason", [
    ("flap_differential_deg = 1.0 }", "thrust_symmetric_N = 1.0 }", "combination[0].controls.thrust_symmetric_N",
     "is not in deg, the unit of 'outboard_flap_deg'"),
    ("flap_differential_deg = 1.0 }", "flap_outer_deg = 1.0 }", "combination[0].controls.flap_outer_deg",
     "no control of this file named 'flap_outer_deg'"),
    ("= 1.0, flap_differential_deg = 1.0 }", "= 0.0, flap_differential_deg = 0 }", "combination[0].controls",
     "every coefficient is 0"),
    ("controls = { flap_symmetric_deg = 1.0, flap_differential_deg = 1.0 }", "controls = 'all'",
     "combination[0].controls", "expected a table"),
    ('name = "outboard_flap_deg"', 'name = "flap_symmetric_deg"', "combination[0].name", "is a control of this file"),
    ('name = "outboard_flap_deg"', 'name = "outboard_flap"', "combination[0].name", "must be '<control group>_deg'"),
    ("weight = { dc_gain = 1.0, hf_gain = 0.01, corner_rad_s = 1.0 }", "", "combination[0].weight",
     "missing required key 'weight'"),
    ("flap_differential_deg = 1.0 }", "flap_differential_deg = '1' }",
     "combination[0].controls.flap_differential_deg", "expected a number"),
])
def test_a_bad_combination_is_refused_with_its_key(tmp_path, old, new, where, reason):
    assert COMBINED.count(old) == 1
    path = write(tmp_path, COMBINED.replace(old, new))
    with pytest.raises(DesignSpecError) as info:
        load_design_spec(path)
    assert info.value.where.startswith(where) and reason in info.value.reason, str(info.value)


@pytest.mark.parametrize("old, new, where, reason", [
    ("[design]", "bogus = 1\n[design]", "bogus", "unknown key 'bogus'"),
    ("order = 20", "order = 1", "design.order", "must be >= 2"),
    ("order = 20", "order = 20.5", "design.order", "expected an integer"),
    ("order = 20", "", "design.order", "missing required key 'order'"),
    ("decay_rate_1_s = 0.1", "decay_rate_1_s = -0.1", "design.decay_rate_1_s", "must be non-negative"),
    ("decay_rate_1_s = 0.1", "decay_rate_1_s = 0.1\nband_rad_s = 0", "design.band_rad_s", "must be positive"),
    ("decay_rate_1_s = 0.1", "decay_rate_1_s = 0.1\nreduction_scaling = 'some'", "design.reduction_scaling",
     "must be one of 'weights', 'none'"),
    ("corner_rad_s = 0.5 }", "corner_rad_s = 0.05 }", "measurement[0].performance.corner_rad_s",
     "must exceed design.decay_rate_1_s = 0.1"),
    ("hf_gain = 0.1, corner", "hf_gain = 0.1, corner_Hz = 1, corner", "measurement[0].performance",
     "unknown key 'corner_Hz'"),
    ("{ dc_gain = 1.0, hf_gain = 0.1,", "{ dc_gain = -1.0, hf_gain = 0.1,", "measurement[0].performance.dc_gain",
     "must be non-negative"),
    ("corner_rad_s = 0.5 }", "corner_rad_s = 0.5, order = 0 }", "measurement[0].performance.order",
     "must be >= 1"),
    ("noise = 0.01", "noise = 0", "measurement[0].noise", "must be positive"),
    ("noise = 0.01", "noise = { dc_gain = 0.01, hf_gain = 0, corner_rad_s = 5 }", "measurement[0].noise.hf_gain",
     "must be positive"),
    ("noise = 0.01", "noise = 'low'", "measurement[0].noise", "expected a number, got a string"),
    ('name = "M2_mid"', 'name = "v2_mid"', "measurement[1].name", "duplicate measurement name 'v2_mid'"),
    ('performance = 5e-4\n', '', "measurement[1].performance", "missing required key 'performance'"),
    ('name = "thrust_symmetric_N"', 'name = "thrust_symmetric"', "control[1].name",
     "must be '<control group>_deg' or '<engine group>_N'"),
    ("weight = { dc_gain = 0.1, hf_gain = 2.5", "weight = { dc_gain = 0.1, hf_gain = 0.0", "control[0].weight.hf_gain",
     "must be positive"),
    ("weight = { dc_gain = 0.1, hf_gain = 2.5", "weight = { dc_gain = 0.0, hf_gain = 2.5", "control[0].weight.dc_gain",
     "must be positive"),
    ('gust = "one_minus_cos"', 'gust = "sine"', "disturbance[0].gust", "must be one of 'cosine'"),
    ('gust = "one_minus_cos"', 'gust = "one_minus_cos"\ncontrol = "flap_symmetric_deg"', "disturbance[0]",
     "exactly one of 'gust'"),
    ('control = "flap_symmetric_deg"\nweight = 20.0', 'control = "flap_differential_deg"\nweight = 20.0',
     "disturbance[1].control", "no control of this file named 'flap_differential_deg'"),
    ('gust = "one_minus_cos"', 'control = "thrust_symmetric_N"', "disturbance", "at least one gust channel"),
    ("[design]", "[checks]\ndesign_gust = { t_g_s = 1.0, step_s = 2.0 }\n[design]", "checks.design_gust.step_s",
     "must not exceed t_g_s"),
    ("[design]", "[checks]\ndesign_gust = { t_g_s = 5.0, t_end_s = 4.0 }\n[design]", "checks.design_gust.t_end_s",
     "must be > 5"),
    ("[design]", "[checks]\nrobustness_payloads_kg = [150, -1]\n[design]", "checks.robustness_payloads_kg[1]",
     "must be non-negative"),
    ("order = 20", "order = = 20", "line 3", "TOML syntax error"),
])
def test_a_bad_file_names_the_file_the_key_and_the_reason(tmp_path, old, new, where, reason):
    assert old in MINIMAL
    path = write(tmp_path, MINIMAL.replace(old, new, 1))
    with pytest.raises(DesignSpecError) as info:
        load_design_spec(path)
    err = info.value
    assert err.path == str(path) and err.where.startswith(where) and reason in err.reason, str(err)
    assert str(err).startswith(f"{path}: {err.where}: ")
    assert isinstance(err, InputError)


def test_an_unreadable_file(tmp_path):
    with pytest.raises(DesignSpecError, match="cannot read the file"):
        load_design_spec(tmp_path / "missing.toml")


def test_a_weight_is_its_transfer_function():
    """W(s) = ((b^(1/n) s/w + a^(1/n)) / (s/w + 1))^n at a few frequencies, against the
    python-control realisation; the limits are the DC and high-frequency gains."""
    for weight in (Weight(0.1, 2.5, 50.0), Weight(4.0, 0.2, 0.5, order=2), Weight(0.0, 5.0, 0.25),
                   Weight(3.0, 3.0)):
        sys = weight.statespace(2.0)
        for w in (0.0, 0.3, 7.0, 1e7):
            s = 1j * w
            n = weight.order
            expected = 2.0 * weight.dc_gain if weight.constant else \
                2.0 * ((weight.hf_gain ** (1 / n) * s / weight.corner_rad_s + weight.dc_gain ** (1 / n))
                       / (s / weight.corner_rad_s + 1.0)) ** n
            assert complex(np.asarray(sys(s)).squeeze()) == pytest.approx(expected, rel=1e-9, abs=1e-12)
        assert sys.nstates == (0 if weight.constant else weight.order)


def test_the_cli_reports_a_bad_design_file_in_one_line(tmp_path, capsys, models_dir):
    from flexase.cli import main

    path = write(tmp_path, MINIMAL.replace("order = 20", "order = 1"))
    assert main(["design", str(models_dir / "flying_wing.toml"), "--spec", str(path), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"flexase: error: {path}: design.order: must be >= 2 (got 1)"


def test_a_file_that_does_not_fit_the_model(tmp_path, models_dir):
    """Measurements and controls are checked against the model at design time."""
    from flexase import design_hinf

    path = write(tmp_path, MINIMAL.replace('name = "M2_mid"', 'name = "M3_tip"'))
    with pytest.raises(DesignSpecError) as info:
        design_hinf(models_dir / "flying_wing.toml", path, n_modes=8, checks=False)
    assert info.value.where == "measurement[1].name" and "no measurement 'M3_tip'" in info.value.reason
    path = write(tmp_path, MINIMAL.replace('"thrust_symmetric_N"', '"thrust_vector_N"', 1))
    with pytest.raises(DesignSpecError, match=r"control\[1\].name: no control input 'thrust_vector_N'"):
        design_hinf(models_dir / "flying_wing.toml", path, n_modes=8, checks=False)


def test_a_model_without_a_design_file(tmp_path, models_dir):
    from flexase import design_hinf

    copy = tmp_path / "wing.toml"
    copy.write_text((models_dir / "flying_wing.toml").read_text())
    with pytest.raises(InputError, match="no design file for this model"):
        design_hinf(copy, n_modes=8, checks=False)


def documented(text: str) -> dict:
    from test_model_docs import documented_tables  # the model files' documentation parser

    return documented_tables(text)


def check_docs_against_the_loader(text: str) -> None:
    import re

    from flexase.synthesis.spec import _TABLES

    tables = documented(text)
    kinds = {"design": "design", "checks": "checks", "checks.design_gust": "design_gust",
             "measurement": "measurement", "control": "control", "combination": "combination",
             "disturbance": "disturbance"}
    assert set(tables) == set(kinds)
    assert {name.split(".")[0] for name in tables} == set(_TABLES[""][1])
    for name, kind in kinds.items():
        required, optional = _TABLES[kind]
        assert tables[name]["required"] == set(required), name
        assert tables[name]["optional"] == set(optional), name
    form = re.search(r"^\| `(\{[^`]*\})` \|", text, flags=re.M).group(1)
    assert set(re.findall(r"(\w+) =", form)) == set(_TABLES["weight"][0]) | set(_TABLES["weight"][1])


def test_docs_design_files_match_the_loader():
    check_docs_against_the_loader((REPO / "docs" / "design-files.md").read_text())


def test_the_docs_check_catches_an_undocumented_key():
    text = (REPO / "docs" / "design-files.md").read_text()
    with pytest.raises(AssertionError):
        check_docs_against_the_loader(text.replace("| `gamma_margin` |", "| `margin` |"))
