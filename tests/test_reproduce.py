"""``flexase reproduce --quick``: every result row, the page and its figures, the rerun."""

from __future__ import annotations

import base64
import json
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

from flexase.cli.main import main
from flexase.reproduce import reproduce, settings_for
from flexase.reproduce.run import COMPARE_FOLDER, CONTROLLER_SECTIONS
from flexase.reproduce.sections import SECTIONS
from flexase.reproduce.paper import CAPTIONS, NO_NUMBER, PAPER, PaperValue
from flexase.reproduce.rows import ROW_KEYS, VERDICTS, verdict

# What the issue lists, as the paper names its figures and tables.
RESULTS_OF_THE_ISSUE = {"Table 2", "Fig. 4", "Fig. 5", "Fig. 6", "Fig. 7", "Fig. 9", "Fig. 10", "Fig. 11", "Fig. 12",
                        "Fig. 13", "Fig. 14-15", "Fig. 16-17", "Fig. 18-19", "Fig. 20-21", "Table 4", "Table 5"}


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    run = subprocess.run([sys.executable, "-m", "flexase", "reproduce", "--quick", "--workers", "2", "--out",
                          str(out)], capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stderr
    return out, json.loads((out / "results.json").read_text()), run


def test_every_row_carries_the_keys(quick):
    out, data, _ = quick
    rows = data["rows"]
    assert {r["id"] for r in rows} == set(PAPER)  # every result, once
    assert len(rows) == len(PAPER)
    for r in rows:
        assert set(ROW_KEYS) <= set(r), r["id"]
        assert r["verdict"] in VERDICTS
        assert (r["paper_value"] == NO_NUMBER) == (r["verdict"] == "no paper number"), r["id"]
        assert (r["verdict"] == "off") == bool(r["why"]), r["id"]
        assert r["caption"] == CAPTIONS[r["figure_ref"]]
        assert r["paper_where"] or r["verdict"] == "no paper number"
        assert (out / r["figure"]).is_file(), r["figure"]
    assert {r["figure_ref"] for r in rows} == RESULTS_OF_THE_ISSUE
    assert data["counts"] == {v: sum(r["verdict"] == v for r in rows) for v in VERDICTS}


def test_published_numbers_that_match(quick):
    """The Goland flutter point (Table 2) and the flying wing's mode order (Fig. 4,
    Table 4) are published numbers flexase reproduces even on the quick settings."""
    rows = {r["id"]: r for r in quick[1]["rows"]}
    for key in ("goland_flutter_speed_m_s", "goland_flutter_frequency_rad_s", "first_four_modes",
                "symmetric_mode_types", "rigid_phugoid_stable", "closed_loop_stable", "most_excited_states"):
        assert rows[key]["verdict"] == "matches", (key, rows[key]["flexase_value"])
    assert abs(rows["goland_flutter_speed_m_s"]["flexase_value"] - 139.0) < 1.0


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.tables, self.text = {}, 0, []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images[attrs["alt"]] = attrs["src"]
        self.tables += tag == "table"

    def handle_data(self, data):
        self.text.append(data)


def test_the_page_parses_and_shows_each_figure(quick):
    out, data, _ = quick
    page = _Page()
    page.feed((out / "index.html").read_text(encoding="utf-8"))
    page.close()
    for name in {r["figure"] for r in data["rows"]}:
        src = page.images[name]
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1]) == (out / name).read_bytes()
    text = " ".join(page.text)
    for verdict_name, count in data["counts"].items():
        assert f"{verdict_name} {count}" in " ".join(text.split())
    assert all(CAPTIONS[ref][:40] in text for ref in RESULTS_OF_THE_ISSUE)


def test_a_rerun_reuses_every_section(quick):
    out, data, _ = quick
    again = reproduce(out, settings_for(True, workers=1), progress=False)
    assert again.rows == data["rows"]
    assert sorted(again.reused) == sorted([*SECTIONS, *(f"{COMPARE_FOLDER}/{n}" for n in CONTROLLER_SECTIONS)])


def test_the_paper_design_with_the_shipped_one_beside(quick):
    """The default run is the paper's design; every controller-dependent result also carries
    the shipped design's value and figure (from its own run in compare/), the rest none."""
    out, data, _ = quick
    assert data["settings"]["spec"] == "models/flying_wing_hinf_paper.toml"
    assert data["settings"]["compare_spec"] == "models/flying_wing_hinf.toml"
    assert not Path(data["settings"]["models"]).is_absolute()
    rows = {r["id"]: r for r in data["rows"]}
    assert rows["reduced_order_states"]["flexase_value"] == 20  # the paper's 20-state reduction
    assert rows["reduced_order_states"]["compare_value"] == 30  # the shipped one keeps 30
    stored = json.loads((out / COMPARE_FOLDER / "design" / "rows.json").read_text())
    assert {r["id"]: r["flexase_value"] for r in stored["rows"]}["design_gust_peak_flap_deg"] == \
        rows["design_gust_peak_flap_deg"]["compare_value"]
    controller_ids = {r["id"] for r in data["rows"] if r["compare_figure"]}
    assert {"fig19_returned_cases", "table4_q1_2_J", "gusts_flap_correlation"} <= controller_ids
    assert "goland_flutter_speed_m_s" not in controller_ids
    for r in data["rows"]:
        assert (r["compare_figure"] is None) == (r["id"] not in controller_ids)
        if r["compare_figure"]:
            assert r["compare_figure"].startswith(f"{COMPARE_FOLDER}/") and (out / r["compare_figure"]).is_file()
    assert all("(full reading)" in r["result"] for r in data["rows"] if r["id"].startswith("table5_"))


def _models_copy(tmp_path):
    import shutil

    models = Path(__file__).resolve().parents[1] / "models"
    folder = tmp_path / "models"
    folder.mkdir(parents=True)
    for name in ("goland.toml", "flying_wing.toml", "flying_wing_hinf.toml", "flying_wing_hinf_paper.toml"):
        shutil.copy(models / name, folder / name)
    return folder


def test_the_reuse_key_follows_the_contents_not_the_paths(tmp_path):
    """Stored sections are reused when the models and design file hold the same bytes (moved or
    not) and never after an edit of either, or under another flexase version."""
    import flexase

    first = _models_copy(tmp_path / "a")
    key = settings_for(True, models=first).key()
    assert key == settings_for(True, models=_models_copy(tmp_path / "b")).key()
    assert key["flexase_version"] == flexase.__version__ and "spec" not in key and "models" not in key
    spec = first / "flying_wing_hinf_paper.toml"
    spec.write_text(spec.read_text().replace("order = 20 ", "order = 22 "))
    assert settings_for(True, models=first).key() != key
    wing = _models_copy(tmp_path / "c") / "flying_wing.toml"
    wing.write_text(wing.read_text() + "\n# an edit\n")
    assert settings_for(True, models=wing.parent).key() != key
    outside = settings_for(True, models=first).shown()
    assert outside["models"] == str(first)  # outside the repository: as given


def test_the_comparison_design_can_be_chosen_or_dropped(tmp_path, capsys):
    folder = _models_copy(tmp_path)
    assert settings_for(True, models=folder).compare_spec == folder / "flying_wing_hinf.toml"
    assert settings_for(True, models=folder, spec=folder / "flying_wing_hinf.toml").compare_spec is None
    assert settings_for(True, models=folder, compare_spec=None).compare_spec is None
    assert main(["reproduce", "--quick", "--models", str(folder), "--compare-spec", str(tmp_path / "no.toml"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "comparison design file" in capsys.readouterr().err


def test_the_progress_bar(quick):
    stderr = quick[2].stderr
    assert "[" in stderr and "Fig. 19 u_g = 2 m/s, t_g = 5 s" in stderr and "ETA" in stderr


@pytest.mark.parametrize("paper, value, expected", [
    (PaperValue(139.0, "", "rel", 0.01), 140.0, "matches"), (PaperValue(139.0, "", "rel", 0.01), 142.0, "close"),
    (PaperValue(139.0, "", "rel", 0.01), 150.0, "off"), (PaperValue(3.0, "", "abs", 0.1), 3.25, "close"),
    (PaperValue(100.0, "", "factor", 2.0), 30.0, "close"), (PaperValue(100.0, "", "factor", 2.0), 300.0, "close"),
    (PaperValue(100.0, "", "factor", 2.0), 20.0, "off"), (PaperValue(1e-4, "", "max"), 2e-4, "close"),
    (PaperValue(1e-4, "", "max"), 5e-5, "matches"), (PaperValue(20.0, "", "min"), 25.0, "matches"),
    (PaperValue(("a", "b", "c", "d"), "", "equal"), ["a", "b", "c", "x"], "close"),
    (PaperValue(True, "", "equal"), False, "off"), (PaperValue(2.0, "", "rel", 0.1), None, "off"),
    (PaperValue(2.0, "", "rel", 0.1), float("nan"), "off")])
def test_verdicts(paper, value, expected):
    assert verdict(paper, value) == expected


def test_bad_models_folder(tmp_path, capsys):
    assert main(["reproduce", "--quick", "--models", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "no goland.toml" in capsys.readouterr().err


def test_bad_design_file(tmp_path, capsys):
    models = Path(__file__).resolve().parents[1] / "models"
    assert main(["reproduce", "--spec", str(tmp_path / "none.toml"), "--models", str(models),
                 "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_the_paper_table_is_well_formed():
    kinds = {"rel", "abs", "factor", "max", "min", "equal"}
    for key, paper in PAPER.items():
        assert paper == NO_NUMBER or (isinstance(paper, PaperValue) and paper.kind in kinds and paper.where), key


def test_the_paper_page_links_its_figures_from_its_own_folder():
    """docs/paper.md links figures relative to itself (GitHub and the site both resolve them)."""
    import re

    page = Path(__file__).resolve().parents[1] / "docs" / "paper.md"
    links = re.findall(r"\]\(([^)\s]+\.png)\)", page.read_text(encoding="utf-8"))
    assert links
    for link in links:
        assert (page.parent / link).is_file(), link
