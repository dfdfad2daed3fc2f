"""Bad input: a clear error naming the parameter and what was expected."""
import math

import pytest

from muscle_fmu import cli

from muscle_fmu.model import reference
from muscle_fmu.model.params import ModelError, resolve


@pytest.mark.parametrize("name,value,match", [
    ("R_in", 0.0, r"R_in = 0 Ohm is outside its range \(0, inf\]"),
    ("R_in", -5.0, r"R_in = -5 Ohm is outside its range"),
    ("C", 0.0, r"C = 0 F is outside its range \(0, inf\]"),
    ("alpha", 0.0, r"alpha = 0 1 is outside its range \(0, 1\)"),
    ("alpha", 1.0, r"alpha = 1 1 is outside its range \(0, 1\)"),
    ("t_0", -0.001, r"t_0 = -0.001 s is outside its range \[0, 10\]"),
    ("k_sr", -1.0, r"k_sr = -1 L/mol is outside its range \[0, 1e\+06\]"),
    ("tau_sr", 1e-5, r"tau_sr = 1e-05 s is outside its range \[0.0001, 10000\]"),
    ("pulse_width", 1 / 35, r"pulse_width = .* must be shorter than the pulse period"),
    ("f_max", math.nan, r"f_max = nan is not finite"),
    ("amplitude", math.inf, r"amplitude = inf is not finite"),
])
def test_bad_parameter_names_itself(name, value, match):
    with pytest.raises(ModelError, match=match):
        resolve({name: value})
    with pytest.raises(ModelError, match=match):   # the solver never starts on it
        reference.simulate({name: value}, 0.01)


def test_unknown_parameter():
    with pytest.raises(ModelError, match="unknown parameter 'R_inn'"):
        resolve({"R_inn": 1.0})


def test_cli_reports_bad_input_without_traceback(capsys, tmp_path):
    out = tmp_path / "t.csv"
    assert cli.main(["simulate", "--set", "bogus=1", "--out", str(out)]) == 2
    assert "unknown parameter 'bogus'" in capsys.readouterr().err
    assert cli.main(["simulate", "--protocol", "nope"]) == 2
    assert "unknown protocol 'nope'" in capsys.readouterr().err
    assert cli.main(["simulate", "--set", "C=abc"]) == 2
    assert "'abc' is not a number" in capsys.readouterr().err
    assert not out.exists()   # nothing half-written
