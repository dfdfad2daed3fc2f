"""documentation/ inside the FMU: index.html with the variable table and docs/model.md
rendered to HTML (Python-Markdown), and the figures it shows. FMU browsers show it offline,
so nothing on the page leaves the FMU: images are shipped beside it, links to files the FMU
does not carry become their text, and source paths of this project (../shared/...) are
named in words. The equations are the Markdown's indented blocks, typeset as plain HTML
(typeset.py: italics, subscripts, Greek letters; no MathML renderer or script needed)."""
from __future__ import annotations

import html
import re
from pathlib import Path

import markdown

from muscle_fmu.fmu import typeset
from muscle_fmu.model.variables import VALUE_REFERENCE, VARIABLES

# paths in docs/model.md that mean nothing inside the FMU, as the FMU's reader should see them
PATHS = {"../shared/seed/muscle-model-paper.txt": "the paper (Table I and eqs. (1)-(16); not in the FMU)"}
STYLE = ("body{font-family:sans-serif;max-width:60em;margin:1em auto;line-height:1.4}"
         "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #999;padding:2px 4px}"
         "pre{background:#f4f4f4;padding:0.5em;overflow-x:auto}img{max-width:100%}" + typeset.STYLE)


def _table() -> str:
    rows = ["<tr><th>vr</th><th>name</th><th>causality</th><th>variability</th><th>unit</th>"
            "<th>start</th><th>range</th><th>description</th><th>provenance</th></tr>"]
    for v in VARIABLES:
        cells = [VALUE_REFERENCE[v.name], v.name, v.causality, v.variability, v.unit,
                 "" if v.start is None else f"{v.start:g}",
                 v.range_text() if v.causality in ("parameter", "input") else "",
                 v.description, v.provenance]
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>")
    return "<table id='variables'>\n" + "\n".join(rows) + "\n</table>"


def _local(body: str, docs: Path) -> tuple[str, list[Path]]:
    """The rendered body with every image that exists in docs/ kept (and listed to ship) and
    every other image or link reduced to its text."""
    shipped = []

    def image(m):
        src, alt = m.group("src"), m.group("alt")
        if "/" not in src and (docs / src).is_file():
            shipped.append(docs / src)
            return m.group(0)
        return html.escape(alt)

    def link(m):
        return m.group(0) if m.group("href").startswith("#") else m.group("text")

    body = re.sub(r'<img alt="(?P<alt>[^"]*)" src="(?P<src>[^"]*)"\s*/?>', image, body)
    body = re.sub(r'<a href="(?P<href>[^"]*)">(?P<text>.*?)</a>', link, body, flags=re.S)
    return body, shipped


def members(root: Path) -> dict[str, bytes]:
    """{path in the FMU: bytes} of documentation/."""
    docs = root / "docs"
    text = (docs / "model.md").read_text(encoding="utf-8")
    for path, words in PATHS.items():
        text = text.replace(f"`{path}`", words)
    body, shipped = _local(typeset.equations(markdown.markdown(text, extensions=["tables", "fenced_code"])), docs)
    page = ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'><title>muscle FMU</title>"
            f"<style>{STYLE}</style></head><body>\n"
            "<h1>muscle: skeletal-muscle contraction under electrical stimulation</h1>\n"
            "<h2>Variables</h2>\n" + _table() + "\n<h2>Equations (docs/model.md)</h2>\n<div id='model'>\n"
            + body + "\n</div>\n</body></html>\n")
    out = {"documentation/index.html": page.encode()}
    out.update({f"documentation/{p.name}": p.read_bytes() for p in shipped})
    return out
