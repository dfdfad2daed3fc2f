"""The equations of docs/model.md (its indented blocks: one equation a line, then, after
three or more spaces, its label or remark) typeset as plain HTML for the FMU's
documentation page, which hosts show offline (no MathML renderer or script needed):
variables in italics with their subscripts (k_s0 -> k<sub>s0</sub>), Greek names as
letters, ^x and ^{...} as superscripts, true minus signs and relations, one table row per
equation with its label beside it."""
from __future__ import annotations

import html
import re

GREEK = {"alpha": "α", "beta": "β", "tau": "τ", "zeta": "ζ", "sigma": "σ", "pi": "π", "kappa": "κ",
         "Delta": "Δ", "inf": "∞"}
# function names, the differential d, Euler's e, units and the words of remarks: upright
ROMAN = {"exp", "ln", "sign", "max", "min", "O", "der", "d", "e", "eq", "eqs", "for", "rest", "before", "at",
         "us", "reading", "and", "with", "of", "the", "if", "to", "from"}
WORD = re.compile(r"(?<![\w.])([A-Za-z][A-Za-z0-9]*(?:_[A-Za-z0-9]+)*)('*)")
LABEL = re.compile(r"\S(\s{3,})\S")       # a gap after the "=": where the label or remark begins


def _name(word: str) -> str:
    """One identifier: base and subscript, Greek letters, italics for variables."""
    base, _, sub = word.partition("_")
    if word in GREEK:
        return GREEK[word]
    if word in ROMAN:
        return word
    head = GREEK.get(base, f"<i>{base}</i>")
    if not sub:
        return head
    return f"{head}<sub>{'_'.join(GREEK.get(s, s) for s in sub.split('_'))}</sub>"


def _superscripts(text: str) -> str:
    text = re.sub(r"\^\{([^{}]*)\}", lambda m: f"<sup>{m.group(1)}</sup>", text)
    return re.sub(r"\^(-?[\w.]+)", lambda m: f"<sup>{m.group(1)}</sup>", text)


# characters HTML must escape, held as placeholders while tags are made
_HELD = {"<": "\x01", ">": "\x02", "&": "\x03"}
_D = "\x04"          # the upright d of a derivative


def expression(text: str) -> str:
    """One equation (plain text) as HTML."""
    out = text.replace("<=", "≤").replace(">=", "≥").replace("->", "→").replace(" * ", " · ")
    for ch, held in _HELD.items():
        out = out.replace(ch, held)
    out = re.sub(r"(?<![\w.])d([A-Za-z]\w*)/dt\b", _D + r"\1/" + _D + "t", out)   # dX/dt: d upright
    out = _superscripts(out)
    parts = re.split(r"(<[^>]+>)", out)              # leave the tags just made alone
    parts = [p if p.startswith("<") else WORD.sub(lambda m: _name(m.group(1)) + "′" * len(m.group(2)), p)
             for p in parts]
    out = re.sub(r"(^|[\s(\[{=,>])-(?=[\s\w(<|])", lambda m: m.group(1) + "−", "".join(parts))
    out = out.replace(_D, "d")
    for ch, held in _HELD.items():
        out = out.replace(held, html.escape(ch))
    return out


def block(code: str) -> str:
    """An indented block of equations as a table, or the block unchanged (as preformatted
    text) if a line is not an equation."""
    rows = []
    for line in code.strip("\n").splitlines():
        if "=" not in line:
            return f"<pre><code>{html.escape(code)}</code></pre>"
        m = LABEL.search(line, line.index("="))       # the gap after the equation's "="
        eq, note = (line[:m.start(1)], line[m.end(1):]) if m else (line, "")
        rows.append(f"<tr><td class='eq'>{expression(eq.strip())}</td>"
                    f"<td class='note'>{expression(note) if '=' in note else html.escape(note)}</td></tr>")
    return "<table class='equations'>\n" + "\n".join(rows) + "\n</table>"


def equations(body: str) -> str:
    """Every indented code block of the rendered Markdown typeset (fenced blocks with a
    language stay code)."""
    return re.sub(r"<pre><code>(.*?)</code></pre>", lambda m: block(html.unescape(m.group(1))), body, flags=re.S)


STYLE = ("table.equations{border:none;margin:0.6em 0 0.6em 1.5em;font-family:serif;font-size:110%}"
         "table.equations td{border:none;padding:1px 1.5em 1px 0}"
         "table.equations td.note{font-family:sans-serif;font-size:85%;color:#444}")
