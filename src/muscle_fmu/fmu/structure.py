"""Which unknowns depend on which knowns: the FMU's <ModelStructure>, in one place.

CONTINUOUS: dependencies of outputs and derivatives on states and inputs at one
time instant (Continuous-Time/Event Mode and communication points).
PARAMETERS: the parameters each expression reads. Initial unknowns are the
composition: an unknown at the start depends on the inputs it reads, on its
parameters and, through each state it reads, on that state's initial dependencies.
A test perturbs every known in the FMU and checks these lists are complete.
"""
from __future__ import annotations

MECH = ["Ca_th", "a_c2", "f_max", "s_Ca", "k_s0", "a_ms", "k_l", "k_p0", "s_x"]
PULSES = ["amplitude", "frequency", "train_start", "train_duration"]   # a pulse at the start time

CONTINUOUS = {
    "f": ["Ca", "x_ce", "f_load"],
    "x": ["Ca", "x_ce", "f_load"],
    "v": ["v_ext"],
    "i": ["q", "v_ext"],
    "q_c": ["q"],
    "Ca": ["Ca"],
    "f_ce": ["Ca"],
    "der(q)": ["q", "v_ext"],
    "der(q_d)": ["q_d"],
    "der(Ca)": ["q_d", "Ca"],
    "der(x_ce)": ["q_d", "Ca", "x_ce", "f_load"],
}

PARAMETERS = {
    "f": MECH, "x": MECH, "v": PULSES, "i": PULSES + ["R_in", "R_ex", "C"],
    "q_c": [], "Ca": [], "f_ce": ["Ca_th", "a_c2", "f_max", "s_Ca"],
    "der(q)": PULSES + ["R_in", "C"],
    "der(q_d)": PULSES + ["R_in", "C", "t_0"],   # t_0 = 0: the delayed side starts at once
    "der(Ca)": ["a_c1", "q_th", "s_q", "alpha"],
    "der(x_ce)": MECH + ["a_c1", "q_th", "s_q", "alpha", "a_mc1", "a_mc2", "c_0"],
}

# Initial values of the states: q, q_d, Ca start at 0; x_ce at the resting equilibrium.
STATE_INITIAL = {"q": [], "q_d": [], "Ca": [], "x_ce": MECH + ["f_load"]}

OUTPUTS = ["f", "x", "v", "i", "q_c", "Ca", "f_ce"]
DERIVATIVES = ["der(q)", "der(q_d)", "der(Ca)", "der(x_ce)"]


def initial(name: str) -> set[str]:
    """Knowns (inputs, parameters) the start value of `name` depends on."""
    if name in STATE_INITIAL and name not in CONTINUOUS:
        return set(STATE_INITIAL[name])
    deps = set(PARAMETERS.get(name, []))
    for known in CONTINUOUS[name]:
        deps |= set(STATE_INITIAL[known]) if known in STATE_INITIAL else {known}
    return deps


def initial_unknowns() -> list[str]:
    """FMI 2.0: outputs, then states with initial="calculated", then derivatives (index order)."""
    return OUTPUTS + ["q", "q_d", "x_ce"] + DERIVATIVES
