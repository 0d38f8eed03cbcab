"""Sphinx directives that render flexase's measured data into pages, so that no figure
is copied by hand:

``.. flexase-benchmarks::`` every ``docs/data/benchmarks/*.json``
(``docs/data/update_benchmarks.py`` writes them); ``.. flexase-reproduction::`` the
``docs/data/reproduce/results.json`` of the latest ``flexase reproduce`` run.
"""

from __future__ import annotations

import json
from pathlib import Path

from docutils.parsers.rst import Directive
from docutils.statemachine import StringList
from docutils import nodes
from sphinx.util.nodes import nested_parse_with_titles

DATA = Path(__file__).resolve().parents[1] / "data"


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join(_cell(v) for v in value)
    if isinstance(value, dict):
        return "; ".join(f"{k}: {_cell(v)}" for k, v in value.items())
    return str(value).replace("|", "/").replace("\n", " ")


def _table(header: list[str], rows: list[list]) -> list[str]:
    """A list-table in reST."""
    lines = [".. list-table::", "   :header-rows: 1", ""]
    for row in [header, *rows]:
        lines.append(f"   * - {_cell(row[0]) or ' '}")
        lines += [f"     - {_cell(v) or ' '}" for v in row[1:]]
    return lines + [""]


def _records(output) -> tuple[list[dict], dict]:
    """(records as a list of flat dicts, scalar facts) of one benchmark's JSON output."""
    if isinstance(output, list):
        return output, {}
    records = next((v for v in output.values() if isinstance(v, list) and v and isinstance(v[0], dict)), None)
    facts = {k: v for k, v in output.items() if not isinstance(v, (list, dict))}
    if records is None:
        return [facts], {}
    return records, facts


class _Rendered(Directive):
    has_content = False

    def lines(self) -> list[str]:
        raise NotImplementedError

    def run(self):
        node = nodes.container()
        nested_parse_with_titles(self.state, StringList(self.lines(), source="flexase_pages"), node)
        return node.children


class Benchmarks(_Rendered):
    def lines(self) -> list[str]:
        out = []
        for path in sorted((DATA / "benchmarks").glob("*.json")):
            data = json.loads(path.read_text())
            records, facts = _records(data["output"])
            title = f"``{data['benchmark']}``"
            out += [title, "~" * len(title), "", f"``{data['command']}`` (run {data['date']})", ""]
            if facts:
                out += _table(["quantity", "value"], [[k, v] for k, v in facts.items()])
            keys = list(dict.fromkeys(k for r in records for k in r))
            out += _table(keys, [[r.get(k) for k in keys] for r in records])
        return out or ["No benchmark data: run ``python docs/data/update_benchmarks.py``.", ""]


class Reproduction(_Rendered):
    def lines(self) -> list[str]:
        path = DATA / "reproduce" / "results.json"
        if not path.is_file():
            return ["No reproduction data: run ``flexase reproduce --out DIR`` and copy ``DIR/results.json`` to "
                    "``docs/data/reproduce/``.", ""]
        data = json.loads(path.read_text())
        quick = " with ``--quick`` (fewer modes, coarser grids)" if data["quick"] else ""
        settings = data.get("settings", {})
        spec, compare = Path(settings.get("spec") or "").name, settings.get("compare_spec")
        compare = Path(compare).name if compare else None
        beside = (f"; the results that depend on the controller also for ``{compare}`` (column "
                  f"*{compare}*)") if compare else ""
        out = [f"From the latest run{quick}: {len(data['rows'])} results, controller of Fig. 11-21 from "
               f"``{spec}``{beside}.", ""]
        out += _table(["verdict", "results"], [[k, v] for k, v in data["counts"].items()])
        from flexase.reproduce.paper import CAPTIONS

        groups: dict[str, list] = {ref: [] for ref in CAPTIONS}  # the paper's order
        for row in data["rows"]:
            groups.setdefault(row["figure_ref"], []).append(row)
        for ref, rows in ((ref, rows) for ref, rows in groups.items() if rows):
            out += [ref, "~" * len(ref), "", f"*Paper:* {rows[0]['caption']}", ""]
            extra = [compare] if compare else []
            main = f"flexase, {spec}" if compare else "flexase"
            out += _table(["result", "paper", "where", main, *extra, "unit", "verdict"],
                          [[r["result"], r["paper_value"], r["paper_where"], r["flexase_value"],
                            *([r.get("compare_value")] if compare else []), r["unit"],
                            r["verdict"] + (f" ({r['why']})" if r["why"] else "")] for r in rows])
        return out


def setup(app):
    app.add_directive("flexase-benchmarks", Benchmarks)
    app.add_directive("flexase-reproduction", Reproduction)
    return {"parallel_read_safe": True, "version": "1"}
