"""Which unknowns depend on which knowns: the FMU's <ModelStructure>, in one place.

CONTINUOUS: dependencies of outputs and derivatives on the states x_ce_rel (x_ce, counted
from the imposed end at an imposed length) and fd (the force depression) and inputs at
one time instant (Continuous-Time/Event Mode and communication points). Charge,
delayed charge, calcium, the activation's Ca_act, the SR store, the force capacity and the
calcium buffer are functions of time between events, so
at one instant they depend on no state and no input: v_ext reaches them through
the delay history only (the charge after the instant at which it is set).
PARAMETERS: the parameters each expression reads. Initial unknowns are the
composition: an unknown at the start depends on the inputs it reads, on its
parameters and, through each state it reads, on that state's initial dependencies.
A test perturbs every known in the FMU and checks these lists are complete.
"""
from __future__ import annotations

from muscle_fmu.model.variables import OUTPUT_NAMES

LENGTH = ["fl_w", "x_opt", "a_cl", "f_pe", "l_pe", "mechanics"]
MECH = ["Ca_th", "a_c2", "f_max", "s_Ca", "k_s0", "a_ms", "k_l", "k_p0", "s_x"] + LENGTH
PULSES = ["amplitude", "frequency", "train_start", "train_duration"]   # a pulse at the start time

CONTINUOUS = {
    "f": ["x_ce_rel", "f_load", "x_in"],    # f_load: the load spring; x_in: the imposed length
    "x": ["x_ce_rel", "f_load", "x_in"],
    "v": ["v_ext"],
    "i": ["v_ext"],
    "q_c": [],
    "Ca": [],
    "Ca_act": [],
    "f_ce": ["x_ce_rel", "x_in", "fd"],      # the force-length (x_ce = x_ce_rel + x_in), the depression
    "sr": [],
    "fc": [],
    "buf": [],
    "der(x_ce_rel)": ["x_ce_rel", "f_load", "x_in", "v_in", "fd"],
    "der(fd)": ["x_ce_rel", "f_load", "x_in", "v_in", "fd"],    # through f_ce and der(x_ce)
    "stretch": ["x_ce_rel", "f_load", "x_in"],
}

PARAMETERS = {
    "f": MECH, "x": MECH, "v": PULSES, "i": PULSES + ["R_in", "R_ex", "C"],
    "q_c": [], "Ca": [], "Ca_act": [], "f_ce": ["Ca_th", "a_c2", "f_max", "s_Ca", "k_fd"] + LENGTH[:3],
    "sr": [], "fc": [], "buf": [],
    "der(x_ce_rel)": MECH + ["a_mc1", "a_mc2", "a_mc3", "c_0", "k_fd"],
    "der(fd)": MECH + ["a_mc1", "a_mc2", "a_mc3", "c_0", "k_fd", "tau_fd"],
    "stretch": MECH,
}

# Initial values of the states: x_ce starts at the resting equilibrium, fd at 0.
STATE_INITIAL = {"x_ce_rel": MECH + ["f_load", "x_in"], "fd": []}

OUTPUTS = OUTPUT_NAMES
DERIVATIVES = ["der(x_ce_rel)", "der(fd)"]
INDICATORS = ["stretch"]     # event indicators, in FMI order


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
    return OUTPUTS + ["x_ce_rel", "fd"] + DERIVATIVES
