"""The page of a reproduction: one self-contained HTML file (figures embedded as PNG)."""

from __future__ import annotations

import base64
import html
from pathlib import Path

from flexase.reproduce.paper import CAPTIONS
from flexase.reproduce.rows import VERDICTS

__all__ = ["write_page"]

_STYLE = """
body { font-family: sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.9em; width: 100%; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
.summary { width: auto; }
.matches { background: #d9f2d9; } .close { background: #fff3c4; } .off { background: #f8d0d0; }
.nonumber { background: #eeeeee; }
.section { display: flex; gap: 1.5em; align-items: flex-start; margin-top: 1em; }
.figures { flex: 2; display: flex; flex-wrap: wrap; gap: 0.5em; }
.figures img { width: 100%; max-width: 520px; border: 1px solid #ddd; }
.figures.many img { max-width: 380px; }
.caption { flex: 1; min-width: 260px; font-style: italic; }
.why { font-size: 0.85em; color: #555; }
"""


def _css(verdict: str) -> str:
    return "nonumber" if verdict == "no paper number" else verdict


def _value(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join(_value(v) for v in value)
    return str(value)


def _image(folder: Path, name: str) -> str:
    data = base64.b64encode((folder / name).read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(name)}" title="{html.escape(name)}" src="data:image/png;base64,{data}">'


def write_page(path, data: dict, folder) -> None:
    """Write the page of ``data`` (what ``results.json`` holds) to ``path``, embedding the
    figures found in ``folder``.

    Raises
    ------
    OSError
        A figure that cannot be read, a page that cannot be written.
    """
    folder = Path(folder)
    rows, counts = data["rows"], data["counts"]
    settings = data.get("settings", {})
    spec, compare = Path(settings.get("spec") or "").name, settings.get("compare_spec")
    compare = Path(compare).name if compare else None
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           "<title>flexase against the paper</title>", f"<style>{_STYLE}</style></head><body>",
           "<h1>flexase against the paper</h1>",
           "<p>Wang, Wynn &amp; Palacios, <em>A Nonlinear Modal Aeroservoelastic Analysis Framework for Flexible "
           f"Aircraft</em>: every quantitative result, re-run by <code>flexase reproduce"
           f"{' --quick' if data['quick'] else ''}</code>"
           f"{' (reduced: fewer modes, coarser grids)' if data['quick'] else ''}.</p>",
           f"<p>Controller of Fig. 11-21: <code>{html.escape(spec)}</code>"
           + (f"; the results that depend on it are shown beside for <code>{html.escape(compare)}</code> "
              "(its figures after the first design's)." if compare else ".") + "</p>",
           '<table class="summary"><tr><th>verdict</th><th>results</th></tr>']
    out += [f'<tr class="{_css(v)}"><td>{v}</td><td>{counts.get(v, 0)}</td></tr>' for v in VERDICTS]
    out.append(f"<tr><td><b>total</b></td><td><b>{len(rows)}</b></td></tr></table>")
    groups: dict[str, list] = {ref: [] for ref in CAPTIONS}  # the paper's order
    for row in rows:
        groups.setdefault(row["figure_ref"], []).append(row)
    groups = {ref: group for ref, group in groups.items() if group}
    for ref, group in groups.items():
        out.append(f"<h2>{html.escape(ref)}</h2>")
        figures = list(dict.fromkeys([r["figure"] for r in group if r["figure"]]
                                     + [r.get("compare_figure") for r in group if r.get("compare_figure")]))
        out.append(f'<div class="section"><div class="figures{" many" if len(figures) > 1 else ""}">')
        out += [_image(folder, name) for name in figures]
        out.append(f'</div><div class="caption">Paper: {html.escape(group[0]["caption"])}</div></div>')
        beside = f"<th>{html.escape(compare)}</th>" if compare else ""
        main = f", {html.escape(spec)}" if compare else ""
        out.append(f"<table><tr><th>result</th><th>paper</th><th>where</th><th>flexase{main}</th>{beside}<th>unit</th>"
                   "<th>tolerance</th><th>verdict</th></tr>")
        for r in group:
            why = f'<div class="why">{html.escape(r["why"])}</div>' if r["why"] else ""
            out.append(f'<tr class="{_css(r["verdict"])}"><td>{html.escape(r["result"])}</td>'
                       f'<td>{html.escape(_value(r["paper_value"]))}</td><td>{html.escape(r["paper_where"] or "")}</td>'
                       f'<td>{html.escape(_value(r["flexase_value"]))}</td>'
                       + (f'<td>{html.escape(_value(r.get("compare_value")))}</td>' if compare else "")
                       + f'<td>{html.escape(r["unit"])}</td>'
                       f'<td>{html.escape(r["tolerance"] or "")}</td><td>{r["verdict"]}{why}</td></tr>')
        out.append("</table>")
    out.append("</body></html>")
    Path(path).write_text("\n".join(out), encoding="utf-8")
