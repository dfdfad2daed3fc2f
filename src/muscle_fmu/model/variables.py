"""The one variable table: every name, unit, default and range of the model.

Everything else reads this table: the reference model, the parameter checks,
the generated C header (fmu_src/vr.h), modelDescription.xml and the docs.
The order of VARIABLES is the order of value references (0, 1, 2, ...).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

INF = math.inf

TABLE_I = "Table I"
PROJECT = "project default"
EXTENSION = "extension (fatigue; docs/model.md, section 4)"
CAPACITY = "extension (force-capacity fatigue; docs/model.md, section 5)"
LENGTH = "extension (force-length; docs/model.md, section 6)"
ACTIVATION = "extension (activation; docs/model.md, section 7)"
VISCOSITY = "extension (active viscosity floor; docs/model.md, section 8)"
DEPRESSION = "extension (force depression after shortening; docs/model.md, section 9)"
BUFFER = "extension (calcium buffer; docs/model.md, section 10)"
SLOW_BUFFER = "extension (a second, slow calcium buffer; docs/model.md, section 10a)"
PORT = "extension (imposed length; docs/model.md, section 6)"


def reading(n: int) -> str:
    return f"reading {n} (docs/model.md)"


@dataclass(frozen=True)
class Var:
    name: str
    causality: str          # parameter | input | output | local | independent
    unit: str
    start: float | None     # None: calculated by the model
    description: str
    provenance: str = ""
    variability: str = "continuous"   # fixed | tunable | continuous
    low: float = -INF       # allowed range; low_open/high_open make it exclusive
    high: float = INF
    low_open: bool = False
    high_open: bool = False
    nominal: float | None = None
    derivative_of: str | None = None  # for der(...) variables

    def range_text(self) -> str:
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        return f"{lo}{self.low:g}, {self.high:g}{hi}"

    def in_range(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        if value < self.low or (self.low_open and value == self.low):
            return False
        return not (value > self.high or (self.high_open and value == self.high))


def _p(name, unit, start, description, provenance, low=-INF, high=INF,
       low_open=False, high_open=False, tunable=False):
    return Var(name, "parameter", unit, start, description, provenance,
               "tunable" if tunable else "fixed", low, high, low_open, high_open)


def _in(name, unit, start, description, low, high):
    return Var(name, "input", unit, start, description, PROJECT, low=low, high=high)


def _out(name, unit, description, nominal=None):
    return Var(name, "output", unit, None, description, PROJECT, nominal=nominal)


POSITIVE = dict(low=0.0, low_open=True)
NONNEG = dict(low=0.0)

PARAMETERS = [
    _p("R_in", "Ohm", 692.0, "intracellular resistance (membrane branch)", TABLE_I, **POSITIVE),
    _p("C", "F", 1.23e-7, "membrane capacitance; its charge is the DHPR charge", TABLE_I, **POSITIVE),
    _p("R_ex", "Ohm", 558.0, "extracellular resistance (parallel path)", TABLE_I, **POSITIVE),
    _p("t_0", "s", 0.0215, "dead time between membrane charge and calcium release", TABLE_I,
       low=0.0, high=10.0),
    _p("q_th", "C", 4.12e-7, "DHPR charge threshold for calcium release", TABLE_I, **NONNEG),
    _p("a_c1", "mol/(L.s.C)", 4.00e10, "calcium release rate per unit charge above q_th",
       reading(1), **NONNEG),
    _p("alpha", "1", 4.41e-32, "forgetting factor of eq. (7); recovery rate k_rec = -ln(alpha)",
       TABLE_I + "; " + reading(2), low=0.0, high=1.0, low_open=True, high_open=True),
    _p("Ca_th", "mol/L", 0.0303, "calcium threshold of the contractile force", TABLE_I, **NONNEG),
    _p("a_c2", "L/mol", 13.6, "calcium coefficient of the contractile force, eq. (8)",
       TABLE_I + "; " + reading(2), **NONNEG),
    _p("f_max", "N", 0.704, "maximum contractile force", TABLE_I, **NONNEG),
    _p("k_s0", "N/m", 6.15e6, "series elastic stiffness at zero force", TABLE_I, **POSITIVE),
    _p("a_ms", "1/m", 3.00e-9, "increase of series stiffness with contractile force", TABLE_I, **NONNEG),
    _p("k_p0", "N/m", 0.0, "parallel elastic stiffness when stretched (0: not considered)",
       TABLE_I + "; " + reading(5), **NONNEG),
    _p("a_mc1", "s/m", 3.49, "viscosity per unit contractile force", TABLE_I, **NONNEG),
    _p("a_mc2", "s/m", 1.00e-10, "velocity decay of the force-dependent viscosity", TABLE_I, **NONNEG),
    _p("c_0", "N.s/m", 2.37, "constant viscosity", TABLE_I, **POSITIVE),
    _p("s_q", "1/C", 1e11, "slope of the charge-threshold sigmoid, eq. (5)", reading(7), **POSITIVE),
    _p("s_Ca", "L/mol", 1e2, "slope of the calcium-threshold sigmoid, eq. (9)", reading(7), **POSITIVE),
    _p("s_x", "1/m", 1e11, "slope of the stretch sigmoid of k_p, eq. (12)", reading(7), **POSITIVE),
    _p("k_sr", "L/mol", 0.0, "fatigue: SR store used per mol/L of calcium released "
       "(0: off, the paper's model)", EXTENSION, low=0.0, high=1e6),
    _p("tau_sr", "s", 1.0, "fatigue: refill time constant of the SR store", EXTENSION,
       low=1e-4, high=1e4),
    _p("k_fc", "L/mol", 0.0, "fatigue: force capacity lost per mol/L of calcium a full store would release "
       "(0: off, the paper's model)", CAPACITY, low=0.0, high=1e6),
    _p("tau_fc", "s", 10.0, "fatigue: recovery time constant of the force capacity", CAPACITY,
       low=1e-3, high=1e5),
    _p("g_fc", "1", 1.0, "the capacity's gain on the force: f_ce is multiplied by 1 - g_fc (1 - fc); 1: by fc, "
       "fatigue (the default); negative: a potentiation that grows with the release, up to 1 - g_fc "
       "(section 5a)", CAPACITY, low=-1e3, high=1.0),
    _p("dCa_fc", "mol/L", 0.0, "the capacity acts on the calcium above Ca_th + dCa_fc only: f_ce = f(Ca; Ca_th) "
       "+ (w - 1) f(Ca; Ca_th + dCa_fc), w = 1 - g_fc (1 - fc) (0: on all of it, w f(Ca; Ca_th); section 5b)",
       CAPACITY, low=0.0, high=10.0),
    _p("tau_act", "s", 0.0, "activation: time constant of the calcium at the contractile sites, "
       "dCa_act/dt = (Ca - Ca_act)/tau_act, which eq. (8) reads (0: off, the paper's model; "
       "else at least 1e-4 s)", ACTIVATION, low=0.0, high=10.0),
    _p("tau_act2", "s", 0.0, "activation: a second lag before tau_act's, dCa_lag/dt = (Ca - Ca_lag)/tau_act2, "
       "which Ca_act then follows in place of Ca (0: one lag; else at least 1e-4 s, with tau_act on)",
       ACTIVATION, low=0.0, high=10.0),
    _p("a_mc3", "s/m", 0.0, "viscosity: velocity-independent viscosity per unit contractile force, "
       "c = a_mc1 f_ce exp(-a_mc2 |dx/dt|) + a_mc3 f_ce + c_0 (0: off, the paper's eq. 13)", VISCOSITY,
       low=0.0, high=1e6),
    _p("k_fd", "1/J", 0.0, "force depression: its growth per joule of the contractile element's shortening "
       "work, dfd/dt = k_fd f_ce max(dx_ce/dt, 0) - fd/tau_fd (0: off, the paper's model)", DEPRESSION,
       low=0.0, high=1e6),
    _p("tau_fd", "s", 0.2, "force depression: its decay time constant", DEPRESSION, low=1e-3, high=1e4),
    _p("k_buf", "1/s", 0.0, "calcium buffer: uptake rate of the empty buffer, dbuf/dt = (k_buf/Ca_buf) Ca "
       "(1 - buf) - buf/tau_buf and dCa/dt loses Ca_buf dbuf/dt (0: off, the paper's model)", BUFFER,
       low=0.0, high=1e5),
    _p("Ca_buf", "mol/L", 100.0, "calcium buffer: its capacity, the calcium it holds when full", BUFFER,
       low=1e-6, high=1e6),
    _p("tau_buf", "s", 0.5, "calcium buffer: the time constant with which it gives calcium back", BUFFER,
       low=1e-4, high=1e4),
    _p("k_buf2", "1/s", 0.0, "slow calcium buffer: a second buffer beside the first, dbuf2/dt = (k_buf2/Ca_buf2) "
       "Ca (1 - buf2) - buf2/tau_buf2, and dCa/dt loses Ca_buf2 dbuf2/dt (0: off)", SLOW_BUFFER,
       low=0.0, high=1e5),
    _p("Ca_buf2", "mol/L", 100.0, "slow calcium buffer: its capacity, the calcium it holds when full", SLOW_BUFFER,
       low=1e-6, high=1e6),
    _p("tau_buf2", "s", 1.0, "slow calcium buffer: the time constant with which it gives calcium back",
       SLOW_BUFFER, low=1e-4, high=1e4),
    _p("fl_w", "m", 0.0, "force-length: width of the active relation exp(-((x_ce - x_opt)/fl_w)^2) "
       "scaling f_max (0: off, the paper's model)", LENGTH, **NONNEG),
    _p("x_opt", "m", 0.0, "force-length: contractile-element shortening x_ce at which the active force "
       "is largest (and a_c2 is a_c2)", LENGTH, low=-1.0, high=1.0),
    _p("a_cl", "1/m", 0.0, "force-length: length dependence of the calcium threshold, Ca_th exp(a_cl (x_ce - "
       "x_opt)): > 0, a longer muscle is more sensitive (0: off)", LENGTH, low=-1e5, high=1e5),
    _p("f_pe", "N", 0.0, "force-length: passive force of the parallel element at x_ce = x_opt, "
       "f_pe exp(-(x_ce - x_opt)/l_pe) (0: off)", LENGTH, **NONNEG),
    _p("l_pe", "m", 1e-3, "force-length: length over which the passive force rises e-fold on stretch",
       LENGTH, low=1e-6, high=1.0),
    _p("mechanics", "1", 0.0, "0: the paper's load spring k_l under f_load; 1: the end displacement "
       "x_in and its velocity v_in are imposed", PORT, low=0.0, high=1.0),
    _p("k_l", "N/m", 100.0, "stiffness of the external load spring", "paper, section III.A",
       tunable=True, **POSITIVE),
    _p("pulse_width", "s", 4e-4, "width of each generated pulse", "paper, section III.A",
       tunable=True, **POSITIVE),
    _p("train_start", "s", 0.0, "time of the first generated pulse", PROJECT, tunable=True, **NONNEG),
    _p("train_duration", "s", 0.3, "length of the pulse train (onsets earlier than start + duration)",
       "paper, section III.A", tunable=True, **NONNEG),
]

# The inputs' ranges: where the model is meant to be used, with a wide margin. Voltages: the
# field stimulators of these preparations give at most about 100 V (the paper: 6.6 V), so
# |v| <= 1 kV; pulse rates: FES and tetani use <= 300 Hz, the membrane (tau 85 us) still
# follows 10 kHz; forces: measured muscles give 0.05-10 N, so |f_load| <= 10 kN. A value
# outside is refused with the range in the message (the FMU and the Python model alike).
INPUT_VOLTS = 1e3
INPUTS = [
    _in("amplitude", "V", 6.6, "pulse amplitude, read at each pulse onset", -INPUT_VOLTS, INPUT_VOLTS),
    _in("frequency", "Hz", 35.0, "pulse frequency, read at each pulse onset (<= 0: no pulses)", -INF, 1e4),
    _in("v_ext", "V", 0.0, "external voltage added to the generated pulses (delayed by t_0 like them)",
        -INPUT_VOLTS, INPUT_VOLTS),
    _in("f_load", "N", 0.0, "external force on the free end of the muscle (positive stretches it; "
        "mechanics = 0)", -1e4, 1e4),
    _in("x_in", "m", 0.0, "imposed displacement of the free end, shortening positive, as the output x "
        "(mechanics = 1; in co-simulation x_in + v_in (t - t_k) within a step). A set holds x_ce, so f "
        "moves by -k_s dx_in (a communication point, Event Mode), except in Continuous-Time Mode, where "
        "the state x_ce_rel = x_ce - x_in holds and x_ce moves with x_in; the directional derivatives "
        "by x_in follow the same rule", -1.0, 1.0),
    _in("v_in", "m/s", 0.0, "imposed velocity dx_in/dt, shortening positive (mechanics = 1)", -100.0, 100.0),
]

OUTPUTS = [
    _out("f", "N", "muscle force (tension in the series spring)", nominal=0.1),
    _out("x", "m", "muscle displacement, contraction positive, 0 at natural length", nominal=1e-3),
    _out("v", "V", "electrode voltage: generated pulses plus v_ext"),
    _out("i", "A", "total electrode current: membrane branch plus v/R_ex", nominal=1e-3),
    _out("q_c", "C", "DHPR charge |q|", nominal=1e-6),
    _out("Ca", "mol/L", "calcium concentration [Ca2+]", nominal=0.1),
    _out("Ca_act", "mol/L", "calcium at the contractile sites, which eq. (8) reads: Ca lagged by tau_act "
         "(and tau_act2 before it; Ca itself with tau_act = 0)", nominal=0.1),
    _out("f_ce", "N", "contractile-element force", nominal=0.1),
    _out("sr", "1", "releasable SR calcium store, fraction full (1 with the extension off)", nominal=1.0),
    _out("fc", "1", "force capacity: the fraction of f_max the muscle can give (1 with k_fc = 0)", nominal=1.0),
    _out("buf", "1", "calcium buffer: the fraction of it bound (0 with k_buf = 0)", nominal=1.0),
]

# The charge, the delayed charge and calcium are exact between events (closed form,
# docs/model.md); the continuous states are the mechanics: x_ce, counted from the
# imposed end at an imposed length, and the force depression fd (0 while it is off). A host controls a state's error relative to its
# size, and there the force is k_s times the distance from that end, not from an
# origin the host chose (docs/model.md, section 6). Its nominal is its real scale:
# importers set absolute tolerances to nominal x rtol.
LOCALS = [
    Var("q", "local", "C", None, "signed charge on the membrane capacitance", PROJECT, nominal=1e-6),
    Var("q_d", "local", "C", None, "membrane charge delayed by t_0: q(t - t_0)", reading(3), nominal=1e-6),
    Var("x_ce", "local", "m", None, "contractile-element shortening", reading(4), nominal=1e-3),
    Var("der(x_ce)", "local", "m/s", None, "contractile-element shortening velocity dx_ce/dt", PROJECT),
    Var("x_ce_rel", "local", "m", None, "the state: x_ce counted from the imposed end, x_ce - x_in "
        "(mechanics = 1: the series spring's stretch), or x_ce itself (mechanics = 0)", PROJECT, nominal=1e-3),
    Var("fd", "local", "1", None, "the state of force depression: the contractile force is f_ce/(1 + fd) "
        "of what it would be (0 with k_fd = 0)", DEPRESSION, nominal=0.1),
]
STATE_NAMES = ["x_ce_rel", "fd"]
_DER_UNITS = {"x_ce_rel": "m/s", "fd": "1/s"}

DERIVATIVES = [
    Var(f"der({s})", "local", _DER_UNITS[s], None, f"time derivative of {s}", PROJECT,
        derivative_of=s)
    for s in STATE_NAMES
]

# The event indicator of the stretch switch (eq. 12), a variable because FMI 3.0 names each
# indicator by a value reference (<EventIndicator>); FMI 2.0 reads the same value by index.
INDICATORS = [
    Var("stretch", "local", "m", None, "event indicator of the parallel spring's stretch switch: "
        "the displacement x where k_p0 > 0, else 1", PROJECT, nominal=1e-3),
]

# The independent variable: FMI 3.0 requires it to be declared (FMI 2.0 allows it).
INDEPENDENT = [Var("time", "independent", "s", None, "simulation time", PROJECT)]

VARIABLES: list[Var] = PARAMETERS + INPUTS + OUTPUTS + LOCALS + DERIVATIVES + INDICATORS + INDEPENDENT
BY_NAME: dict[str, Var] = {v.name: v for v in VARIABLES}
VALUE_REFERENCE: dict[str, int] = {v.name: k for k, v in enumerate(VARIABLES)}
OUTPUT_NAMES = [v.name for v in OUTPUTS]
SETTABLE = [v.name for v in PARAMETERS + INPUTS]


def defaults() -> dict[str, float]:
    """Default values of every parameter and input."""
    return {v.name: v.start for v in PARAMETERS + INPUTS}


def nominal(name: str) -> float:
    v = BY_NAME[name]
    return v.nominal if v.nominal is not None else 1.0
