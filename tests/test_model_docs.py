"""docs/model-files.md (and the README's copy) document exactly the keys the loader accepts
(flexase.model.schema.TABLE_KEYS), with the required ones marked **req**."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from flexase.model.schema import TABLE_KEYS

REPO = Path(__file__).resolve().parents[1]
HEADING = re.compile(r"^(#{3,4}) `\[{1,2}([\w.]+)\]{1,2}`(.*)$")
CODE = re.compile(r"`(\w+)`")


def documented_tables(text: str) -> dict[str, dict]:
    """Table path -> {"required": set, "optional": set, "heading": str, "rows": [cells]}."""
    tables, current, header = {}, None, None
    for line in text.splitlines():
        m = HEADING.match(line)
        if m:
            current = tables.setdefault(m.group(2), {"required": set(), "optional": set(),
                                                     "heading": m.group(3), "rows": []})
            header = None
            continue
        if current is None or not line.startswith("|"):
            if line.startswith("#"):
                current = None
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if header is None:
            header = cells
            continue
        if set("".join(cells)) <= set("-: "):
            continue
        current["rows"].append(cells)
        starts = [i for i, h in enumerate(header) if h == "key"] + [len(cells)]
        for a, b in zip(starts[:-1], starts[1:]):
            keys = CODE.findall(cells[a].split("(")[0])
            rest = " ".join(cells[a + 1:b])
            required = "**req**" in rest and "**req** with" not in rest
            current["required" if required else "optional"].update(keys)
    return tables


def check_against_schema(text: str) -> None:
    tables = documented_tables(text)
    top_required, top_optional = TABLE_KEYS[""]
    top_names = {name.split(".")[0] for name in tables}
    assert top_names == set(top_required) | set(top_optional)
    for name in top_required:
        heading = next(t["heading"] for n, t in tables.items() if n.split(".")[0] == name)
        assert "(req" in heading, name
    for path, (required, optional) in TABLE_KEYS.items():
        if path in ("", "NODE") or path.endswith(".parts"):
            continue
        doc = tables[path]
        subtables = {k for k in set(required) | set(optional) if f"{path}.{k}" in tables}
        assert doc["required"] == set(required) - subtables, path
        assert doc["optional"] == set(optional) - subtables, path
    for group in ("control_group", "engine_group"):
        parts_row = next(r for r in tables[group]["rows"] if r[0] == "`parts`")
        listed = set(re.search(r"\{([^}]*)\}", parts_row[1]).group(1).replace(" ", "").split(","))
        assert listed == set(TABLE_KEYS[f"{group}.parts"][0]) | set(TABLE_KEYS[f"{group}.parts"][1])
    forms = re.findall(r"^\| `(\{[^`]*\})` \|", text, flags=re.M)
    documented_node_keys = {k for form in forms for k in re.findall(r"(\w+) =", form)}
    assert documented_node_keys == set(TABLE_KEYS["NODE"][1])


def test_docs_model_files_match_the_loader():
    check_against_schema((REPO / "docs" / "model-files.md").read_text())


def test_the_readme_links_every_docs_page():
    """The README is the map: every page under docs/ is linked from it, and every link
    into docs/ names a page that exists."""
    readme = (REPO / "README.md").read_text()
    linked = set(re.findall(r"\]\((docs/[\w./-]+\.md)\)", readme))
    pages = {p.relative_to(REPO).as_posix() for p in (REPO / "docs").glob("*.md")}
    assert linked == pages


def test_the_check_catches_an_undocumented_key():
    text = (REPO / "docs" / "model-files.md").read_text()
    broken = text.replace("| `cg_offset` |", "| `cg_offset_m` |")
    with pytest.raises(AssertionError):
        check_against_schema(broken)
