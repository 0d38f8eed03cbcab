"""Issue 25 in campaigns: the tuned 1-cos and von Karman gust kinds of ``[[grid.gust]]``,
the station columns of results.csv, turbulence on both routes, the ``[search]`` table and
the Parquet copy of the results."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from flexase.analyses.campaign import case_id, load_spec, spec_from_dict
from flexase.analyses.campaign.engine import campaign_identity
from flexase.cli import main
from flexase.errors import SpecError

REPO = Path(__file__).resolve().parents[1]


def _data(models_dir, controller, gusts, *, t_end=20.0, **campaign):
    return {"campaign": {"model": str(models_dir / "flying_wing.toml"), "controller": str(controller),
                         "n_modes": 16, "step_s": 0.05, "t_end_s": t_end, **campaign},
            "grid": {"gust": gusts}}


def _toml(data):
    """A spec's tables as TOML (JSON's strings, numbers and arrays are TOML's)."""
    import json

    lines = ["[campaign]", *(f"{k} = {json.dumps(v)}" for k, v in data["campaign"].items()), "[grid]"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in data["grid"].items() if k != "gust"]
    for gust in data["grid"]["gust"]:
        lines += ["[[grid.gust]]", *(f"{k} = {json.dumps(v)}" for k, v in gust.items())]
    return "\n".join(lines) + "\n"


TUNED = {"kind": "tuned_one_minus_cosine", "U_ref_m_s": 2.0, "H_ref_m": 30.0, "H_min_m": 3.0, "H_max_m": 60.0,
         "count": 4}
TURBULENCE = {"kind": "von_karman", "sigma_m_s": [0.5, 1.0], "scale_length_m": 100.0, "seeds": [1, 2, 3],
              "duration_s": 10.0}


# --------------------------------------------------------------------------------------
# the spec
# --------------------------------------------------------------------------------------
def test_tuned_and_turbulence_tables_make_their_cases(models_dir, controller16):
    """A tuned family: one case per H, U = U_ref (H/H_ref)^(1/6), up-gusts (u_g < 0, eq. 45's
    sign), log-spaced H with both ends; turbulence: sigma x L x seeds, the record's length
    in t_g_s; ids distinct and stable, and those of the older kinds unchanged by the new
    (None) fields."""
    spec = spec_from_dict(_data(models_dir, controller16, [TUNED, TURBULENCE]), "test")
    cases = spec.cases()
    tuned = [c for c in cases if c.gust_kind == "tuned_one_minus_cosine"]
    assert [c.gradient_length_m for c in tuned] == pytest.approx(np.geomspace(3.0, 60.0, 4))
    assert [c.u_g_m_s for c in tuned] == pytest.approx([-2.0 * (h / 30.0) ** (1 / 6) for h in
                                                        np.geomspace(3.0, 60.0, 4)])
    assert tuned[0].gust_shape == "uniform" and tuned[0].duration_s == pytest.approx(2 * 3.0 / 12.2)
    turbulence = [c for c in cases if c.gust_kind == "von_karman"]
    assert [(c.sigma_m_s, c.seed) for c in turbulence] == [(s, k) for s in (0.5, 1.0) for k in (1, 2, 3)]
    assert {(c.t_g_s, c.fade_in_s, c.scale_length_m, c.u_g_m_s) for c in turbulence} == {(10.0, 2.0, 100.0, 0.0)}
    identity = campaign_identity(spec, spec.model_path.read_bytes(), controller16.read_bytes())
    ids = [case_id(c, identity) for c in cases]
    assert len(set(ids)) == len(ids) == 4 + 6
    down = spec_from_dict(_data(models_dir, controller16, [{**TUNED, "direction": "down"}]), "test").cases()
    assert [c.u_g_m_s for c in down] == pytest.approx([-c.u_g_m_s for c in tuned])
    # a DARPA case's id is the hash of the fields it had before the turbulence fields came
    import hashlib
    import json
    from dataclasses import asdict

    darpa = spec_from_dict(_data(models_dir, controller16, [{"kind": "darpa", "u_g_m_s": 1.0, "t_g_s": 1.0}]),
                           "test")
    (case,) = darpa.cases()
    old = {k: v for k, v in asdict(case).items() if k not in ("sigma_m_s", "scale_length_m", "seed", "fade_in_s")}
    text = json.dumps({"case": old, "campaign": identity}, sort_keys=True, separators=(",", ":"))
    assert case_id(case, identity) == hashlib.sha256(text.encode()).hexdigest()[:16]


def test_an_explicit_tuned_grid_and_the_stations_key(models_dir, controller16):
    data = _data(models_dir, controller16, [{"kind": "tuned_one_minus_cosine", "U_ref_m_s": 1.0, "H_ref_m": 10.0,
                                             "gradient_length_m": [10.0, 20.0]}], stations=["midspan"])
    spec = spec_from_dict(data, "test")
    assert [c.u_g_m_s for c in spec.cases()] == pytest.approx([-1.0, -2.0 ** (1 / 6)])
    assert (spec.stations, spec.loads, spec.load_stations) == (("midspan",), ("M2_mid",), ("midspan",))


@pytest.mark.parametrize("gust, campaign, key, reason", [
    ({**TURBULENCE, "sigma_m_s": [1.0, -0.5]}, {}, "grid.gust[0].sigma_m_s[1]", "positive"),
    ({**TURBULENCE, "sigma_m_s": 0.0}, {}, "grid.gust[0].sigma_m_s", "positive"),
    ({**TURBULENCE, "duration_s": 17.0}, {}, "grid.gust[0].duration_s", "must come after it"),
    ({**TURBULENCE, "seeds": [1, 1]}, {}, "grid.gust[0].seeds", "distinct"),
    ({**TURBULENCE, "seeds": [1.5]}, {}, "grid.gust[0].seeds[0]", "integer"),
    ({**TURBULENCE, "fade_in_s": 11.0}, {}, "grid.gust[0].fade_in_s", "longer than the record"),
    ({**TURBULENCE, "u_g_m_s": 1.0}, {}, "grid.gust[0].u_g_m_s", "not a key of a 'von_karman' gust"),
    ({**TURBULENCE, "seed": 1}, {}, "grid.gust[0].seed", "unknown key"),
    ({k: v for k, v in TURBULENCE.items() if k != "seeds"}, {}, "grid.gust[0].seeds", "missing"),
    ({**TUNED, "H_max_m": 100.0}, {}, "grid.gust[0].H_max_m", "must come after it"),
    ({**TUNED, "gradient_length_m": [5.0]}, {}, "grid.gust[0].H_min_m", "not both"),
    ({k: v for k, v in TUNED.items() if k != "count"}, {}, "grid.gust[0].count", "missing"),
    ({**TUNED, "H_ref_m": -30.0}, {}, "grid.gust[0].H_ref_m", "positive"),
    ({**TUNED, "direction": "sideways"}, {}, "grid.gust[0].direction", "must be one of"),
    ({**TUNED, "t_g_s": 1.0}, {}, "grid.gust[0].t_g_s", "not a key of a 'tuned_one_minus_cosine' gust"),
    (TUNED, {"stations": ["tip"]}, "campaign.stations", "not load stations"),
    (TUNED, {"stations": "midspan"}, "campaign.stations", "array of station names"),
])
def test_a_spec_that_cannot_be_simulated_is_refused_naming_the_key(models_dir, controller16, tmp_path, capsys,
                                                                    gust, campaign, key, reason):
    """Refused on the spec, before any case (no folder made), one line, exit 2."""
    shutil.copyfile(models_dir / "flying_wing.toml", tmp_path / "flying_wing.toml")
    data = _data(tmp_path, controller16, [gust], **campaign)
    data["campaign"]["model"] = "flying_wing.toml"
    path = tmp_path / "spec.toml"
    path.write_text(_toml(data))
    with pytest.raises(SpecError) as err:
        load_spec(path)
    assert err.value.where == key and reason in err.value.reason, err.value
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    message = capsys.readouterr().err
    assert message.count("\n") == 1 and f"{path}: {key}: " in message
    assert not (tmp_path / "out").exists()
