"""The equations of the FMU's documentation page, typeset (fmu/typeset.py): the HTML
expected for lines of docs/model.md, written out by hand."""
from muscle_fmu.fmu import typeset


def test_variables_subscripts_greek_and_minus():
    assert typeset.expression("k_rec  = -ln(alpha)") == "<i>k</i><sub>rec</sub>  = −ln(α)"
    assert typeset.expression("zeta_Ca = 1 / (1 + exp(-s_Ca (Ca - Ca_th)))") == (
        "ζ<sub>Ca</sub> = 1 / (1 + exp(−<i>s</i><sub>Ca</sub> (<i>Ca</i> − <i>Ca</i><sub>th</sub>)))")


def test_derivatives_primes_relations_and_superscripts():
    assert typeset.expression("c dx_ce/dt = f") == "<i>c</i> d<i>x</i><sub>ce</sub>/d<i>t</i> = <i>f</i>"
    assert typeset.expression("q' = 0 for t < t_0") == "<i>q</i>′ = 0 for <i>t</i> &lt; <i>t</i><sub>0</sub>"
    assert typeset.expression("e^{-k t} + pi^2") == "e<sup>−<i>k</i> <i>t</i></sup> + π<sup>2</sup>"
    assert typeset.expression("d_inf <= 1") == "<i>d</i><sub>∞</sub> ≤ 1"


def test_a_block_is_a_table_with_its_labels_and_other_code_stays_code():
    out = typeset.block("q_c   = |q|                                 (eq. 2)\n")
    assert out == ("<table class='equations'>\n<tr><td class='eq'><i>q</i><sub>c</sub>   = |<i>q</i>|</td>"
                   "<td class='note'>(eq. 2)</td></tr>\n</table>")
    assert typeset.block("./dev test -k fmi3\n") == "<pre><code>./dev test -k fmi3\n</code></pre>"
