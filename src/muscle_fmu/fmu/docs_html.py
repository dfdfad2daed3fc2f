"""documentation/index.html inside the FMU: the equations and the variable table."""
from __future__ import annotations

import html
from pathlib import Path

from muscle_fmu.model.variables import VALUE_REFERENCE, VARIABLES


def _table() -> str:
    rows = ["<tr><th>vr</th><th>name</th><th>causality</th><th>variability</th><th>unit</th>"
            "<th>start</th><th>range</th><th>description</th><th>provenance</th></tr>"]
    for v in VARIABLES:
        cells = [VALUE_REFERENCE[v.name], v.name, v.causality, v.variability, v.unit,
                 "" if v.start is None else f"{v.start:g}",
                 v.range_text() if v.causality in ("parameter", "input") else "",
                 v.description, v.provenance]
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>")
    return "<table border='1' cellspacing='0' cellpadding='3'>\n" + "\n".join(rows) + "\n</table>"


def text(root: Path) -> str:
    model = (root / "docs" / "model.md").read_text(encoding="utf-8")
    return ("<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>muscle FMU</title></head><body>\n"
            "<h1>muscle: skeletal-muscle contraction under electrical stimulation</h1>\n"
            "<h2>Variables</h2>\n" + _table() + "\n<h2>Equations (docs/model.md)</h2>\n<pre>"
            + html.escape(model) + "</pre>\n</body></html>\n")
