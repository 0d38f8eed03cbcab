"""flexase.params: the gust and the plant parameters as values, their one home (shapes,
codes, kinds), their table against the README, and the renamed CLI options."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from flexase.aero.gust import GustShape, darpa_intensity, one_minus_cosine_intensity
from flexase.errors import InputError, PlantError
from flexase.params import (FMU_PARAMETERS, GUST_KINDS, GUST_SHAPE_CODES, GUST_SHAPES, NO_GUST_CODE,
                            PLANT_FIELDS, Gust, PlantParameters, gust_from_code, gust_from_parameters,
                            gust_shape_code)

REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------------------ Gust
def test_gust_defaults_and_fmu_parameters():
    g = Gust(u_g_m_s=0.2, t_g_s=1.0, gust_start_s=0.5, shape="uniform")
    none = {"sigma_m_s": 0.0, "scale_length_m": 762.0, "seed": 0, "fade_in_s": 0.0}
    assert g.fmu_parameters() == {"gust_shape": 3, "u_g_m_s": 0.2, "t_g_s": 1.0, "gust_start_s": 0.5, **none}
    assert Gust().fmu_parameters() == {"gust_shape": 1, "u_g_m_s": 0.0, "t_g_s": 1.0, "gust_start_s": 0.0, **none}
    assert Gust.none() is None
    assert Gust.fmu_parameters_of(None)["gust_shape"] == NO_GUST_CODE == 0
    assert isinstance(Gust(u_g_m_s=np.float64(2.0)).u_g_m_s, float)


@pytest.mark.parametrize("kwargs, name", [
    (dict(u_g_m_s=math.nan), "u_g_m_s"),
    (dict(u_g_m_s="2"), "u_g_m_s"),
    (dict(t_g_s=0.0), "t_g_s"),
    (dict(t_g_s=-1.0), "t_g_s"),
    (dict(gust_start_s=math.inf), "gust_start_s"),
    (dict(shape="triangle"), "gust_shape"),
    (dict(shape=None), "shape"),
    (dict(kind="sharp_edged"), "kind"),
    (dict(kind="one_minus_cosine"), "gradient_length_m"),
    (dict(gradient_length_m=10.0), "gradient_length_m"),
    (dict(sigma_m_s=1.0), "sigma_m_s"),
    (dict(kind="von_karman", sigma_m_s=1.0, scale_length_m=100.0), "seed"),
    (dict(kind="von_karman", sigma_m_s=-1.0, scale_length_m=100.0, seed=1), "sigma_m_s"),
    (dict(kind="von_karman", sigma_m_s=0.0, scale_length_m=100.0, seed=1), "sigma_m_s"),
    (dict(kind="von_karman", sigma_m_s=1.0, scale_length_m=0.0, seed=1), "scale_length_m"),
    (dict(kind="von_karman", sigma_m_s=1.0, scale_length_m=10.0, seed=-2), "seed"),
    (dict(kind="von_karman", sigma_m_s=1.0, scale_length_m=10.0, seed=1.5), "seed"),
    (dict(kind="von_karman", sigma_m_s=1.0, scale_length_m=10.0, seed=1, u_g_m_s=1.0), "u_g_m_s"),
])
def test_gust_rejects_bad_fields_naming_them(kwargs, name):
    with pytest.raises(InputError, match=name):
        Gust(**kwargs)


def test_a_von_karman_gust_round_trips_through_its_fmu_parameters():
    """The turbulence travels to the plant FMU as sigma, L, seed, fade-in and the record's
    length t_g_s; sigma_m_s = 0 is no turbulence; a DARPA strength beside it is refused."""
    g = Gust.von_karman(1.5, 100.0, 7, 30.0, fade_in_s=2.0, gust_start_s=0.5)
    assert (g.kind, g.shape, g.u_g_m_s, g.t_g_s, g.seed) == ("von_karman", "uniform", 0.0, 30.0, 7)
    values = g.fmu_parameters()
    assert values == {"gust_shape": 3, "u_g_m_s": 0.0, "t_g_s": 30.0, "gust_start_s": 0.5, "sigma_m_s": 1.5,
                      "scale_length_m": 100.0, "seed": 7, "fade_in_s": 2.0}
    assert gust_from_parameters(values) == g
    assert gust_from_parameters({**values, "seed": 7.0}) == g  # an FMU host may hand an integral float
    assert gust_from_parameters({**values, "sigma_m_s": 0.0}).kind == "darpa"
    with pytest.raises(PlantError, match="one gust kind at a time"):
        gust_from_parameters({**values, "u_g_m_s": 1.0}, error=PlantError)
    with pytest.raises(InputError, match="sigma_m_s != 0 needs a gust_shape"):
        gust_from_parameters({**values, "gust_shape": 0})
    assert [f.name for f in FMU_PARAMETERS][-4:] == ["sigma_m_s", "scale_length_m", "seed", "fade_in_s"]


def test_one_minus_cosine_gust_is_the_darpa_profile_of_duration_2h_over_v():
    g = Gust.one_minus_cosine(1.5, gradient_length_m=20.0, airspeed_m_s=12.2, shape="one_minus_cos")
    assert g.kind == "one_minus_cosine" and g.gradient_length_m == 20.0
    assert g.t_g_s == 2.0 * 20.0 / 12.2
    t = np.linspace(-0.5, 4.0, 91)
    np.testing.assert_allclose(darpa_intensity(t, g.t_g_s, g.u_g_m_s),
                               one_minus_cosine_intensity(t, 20.0, 12.2, 1.5), rtol=0, atol=1e-14)
    assert g.fmu_parameters()["gust_shape"] == 2
    for bad in (dict(gradient_length_m=0.0, airspeed_m_s=12.2), dict(gradient_length_m=10.0, airspeed_m_s=0.0)):
        with pytest.raises(InputError, match=next(iter(k for k, v in bad.items() if v == 0.0))):
            Gust.one_minus_cosine(1.0, **bad)


def test_gust_codes_round_trip():
    for shape in GUST_SHAPES:
        code = gust_shape_code(shape)
        assert gust_from_code(code, 1.0, 2.0, 0.5) == Gust(1.0, 2.0, 0.5, shape=shape)
    assert gust_from_code(0) is None and gust_shape_code(None) == 0
    with pytest.raises(PlantError, match="gust_shape = 7"):
        gust_from_code(7, error=PlantError)
    with pytest.raises(InputError, match="u_g_m_s != 0 needs a gust_shape"):
        gust_from_code(0, u_g_m_s=1.0)
    with pytest.raises(InputError, match="gust_shape"):
        gust_shape_code("triangle")


def test_the_shapes_are_the_aero_constructors():
    for shape in GUST_SHAPES:
        assert getattr(GustShape, shape)().name == shape
    assert sorted(GUST_SHAPE_CODES.values()) == list(range(1, len(GUST_SHAPES) + 1))
    assert GUST_KINDS == ("darpa", "one_minus_cosine", "von_karman")


def test_the_shapes_codes_and_kinds_have_one_home():
    """Every module that names the gust shapes, their codes or the kinds takes them from
    flexase.params (the same objects), and no other source file spells them out."""
    from flexase.analyses.campaign import case_data, gust_tables
    from flexase.synthesis import spec as design_spec

    import flexase.params as params

    assert design_spec.GUST_SHAPES is params.GUST_SHAPES and gust_tables.GUST_SHAPES is params.GUST_SHAPES
    assert case_data.GUST_KINDS is params.GUST_KINDS
    spelled = re.compile(r"""[([]\s*["']cosine["']\s*[:,]\s*\d*\s*,?\s*["']one_minus_cos["']|"""
                         r"""["']one_minus_cos["']\s*:\s*\d|\(\s*["']darpa["']\s*,\s*["']one_minus_cosine["']""")
    sources = [*(REPO / "src" / "flexase").rglob("*.py"), *(REPO / "fmu_src").glob("*.py")]
    found = [str(p.relative_to(REPO)) for p in sources if p.name != "params.py" and spelled.search(p.read_text())]
    assert found == []
    assert spelled.search((REPO / "src" / "flexase" / "params.py").read_text())


# --------------------------------------------------------------------- PlantParameters
def test_plant_parameters_validate_and_give_the_fmu_values():
    p = PlantParameters(airspeed_m_s=12.2, air_density_kg_m3=1.2, payload_kg=227, n_modes=30.0,
                        gust=Gust(0.2, 1.0))
    assert p.n_modes == 30 and isinstance(p.n_modes, int) and p.payload_kg == 227.0
    values = p.fmu_values()
    assert list(values) == [f.name for f in FMU_PARAMETERS if f.name != "start_at_trim"]
    assert values["u_g_m_s"] == 0.2 and values["gust_shape"] == 1
    assert PlantParameters(12.2, 1.2, 0.0, 30, gust=None).fmu_values()["gust_shape"] == 0
    assert {f.name for f in PLANT_FIELDS} == {*values, "modal_bound"}


@pytest.mark.parametrize("kwargs, name", [
    (dict(airspeed_m_s=None), "airspeed_m_s"),
    (dict(airspeed_m_s=-1.0), "airspeed_m_s"),
    (dict(air_density_kg_m3=math.nan), "air_density_kg_m3"),
    (dict(payload_kg="10"), "payload_kg"),
    (dict(payload_kg=-1.0), "payload_kg"),
    (dict(n_modes="12"), "n_modes"),
    (dict(n_modes=12.5), "n_modes"),
    (dict(n_modes=True), "n_modes"),
    (dict(n_modes=0), "n_modes"),
    (dict(gust="cosine"), "gust"),
    (dict(max_step_s=0.0), "max_step_s"),
    (dict(modal_bound=-1.0), "modal_bound"),
])
def test_plant_parameters_reject_bad_fields_naming_them(kwargs, name):
    base = dict(airspeed_m_s=12.2, air_density_kg_m3=1.2, payload_kg=0.0, n_modes=12)
    with pytest.raises(PlantError, match=name):
        PlantParameters(**{**base, **kwargs})


def test_docs_plant_fmu_table_matches_the_fmu_parameters():
    """Each FMU parameter of flexase.params has its row in docs/fmus.md: name, causality, type, unit."""
    readme = (REPO / "docs" / "fmus.md").read_text()
    rows = {m.group(1): m.group(0) for m in re.finditer(r"^\| `(\w+)` \| parameter \| (\w+) \|([^|]*)\|", readme,
                                                          re.M)}
    for f in FMU_PARAMETERS:
        assert f.name in rows, f.name
        assert rows[f.name].split("|")[3].strip() == f.fmu_type, f.name
        assert rows[f.name].split("|")[4].strip() == f.unit, f.name


def test_readme_lists_the_renamed_keys():
    from flexase.cli.options import RENAMED_OPTIONS

    readme = (REPO / "README.md").read_text()
    table = readme[readme.index("### Renamed keys"):]
    table = table[:table.index("\n\n", table.index("|---"))]
    for renames in RENAMED_OPTIONS.values():
        for old, new in renames.items():
            assert f"`{old}`" in table and f"`{new}`" in table, old
    for old, new in (("darpa_u_g_m_s", "u_g_m_s"), ("darpa_t_g_s", "t_g_s"), ("darpa_start_s", "gust_start_s"),
                     ("gust_ug_m_s", "u_g_m_s"), ("gust_tg_s", "t_g_s")):
        assert re.search(rf"`{old}`[^\n]*`{new}`", table), old


# ------------------------------------------------------------------------ CLI options
@pytest.mark.parametrize("command, old, new, value, expected", [
    ("cosim", ["--gust-ug", "0.3"], ["--u-g-m-s", "0.3"], "u_g_m_s", 0.3),
    ("cosim", ["--gust-tg", "2"], ["--t-g-s", "2"], "t_g_s", 2.0),
    ("cosim", ["--gust-start", "1.5"], ["--gust-start-s", "1.5"], "gust_start_s", 1.5),
    ("contributions", ["--gust-ug", "3"], ["--u-g-m-s", "3"], "u_g_m_s", 3.0),
    ("contributions", ["--gust-tg", "4"], ["--t-g-s", "4"], "t_g_s", 4.0),
    ("gust-response", ["--ug", "1", "2"], ["--u-g-m-s", "1", "2"], "u_g_m_s", [1.0, 2.0]),
    ("gust-response", ["--gust-tg", "3"], ["--t-g-s", "3"], "t_g_s", 3.0),
    ("gust-boundary", ["--ug", "1", "5"], ["--u-g-m-s", "1", "5"], "u_g_m_s", [1.0, 5.0]),
    ("gust-boundary", ["--tg", "2", "7"], ["--t-g-s", "2", "7"], "t_g_s", [2.0, 7.0]),
])
def test_old_cli_options_are_hidden_aliases(command, old, new, value, expected, capsys):
    from flexase.cli.main import build_parser

    parser = build_parser()
    model = [] if command == "cosim" else ["models/flying_wing.toml"]
    default = getattr(parser.parse_args([command, *model]), value)
    assert default != expected
    assert getattr(parser.parse_args([command, *model, *old]), value) == expected
    assert getattr(parser.parse_args([command, *model, *new]), value) == expected
    with pytest.raises(SystemExit):
        parser.parse_args([command, "--help"])
    text = capsys.readouterr().out
    assert new[0] in text and not re.search(rf"{re.escape(old[0])}\b(?!-)", text)
