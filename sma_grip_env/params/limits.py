"""The accepted range of every parameter, and why: one table per parameter block.

Each table maps a field name to a :class:`~sma_grip_env.params.base.Limit`;
:func:`~sma_grip_env.params.base.check_fields` (called first in each block's
``__post_init__``) checks the type and the range of every field against it, so a new field
needs one entry here (``tests/test_limits.py`` fails for a field without one). The ranges
are physical — what a wire, a printed finger, a lab can be — widened where the model is
known to stay well posed, and narrowed where it is not (a value that makes the model
misbehave is rejected here rather than discovered at some later step). Conditions between
fields (As < Af, D > d, Mf above ambient, ...) stay in the blocks' ``__post_init__``.

docs/model.md "Limits" is generated from these tables (:func:`markdown_table`) and a test
checks that it matches.
"""

from __future__ import annotations

import math

from .base import Limit

MM = 1e-3
C0 = 273.15

#: Largest wire current the env (``I_max_A``) and ``sma-grip simulate`` accept, A.
CURRENT_LIMIT_A = 20.0
CURRENT_WHY = ("about 9x the Flexinol 0.015 in rating (2.25 A): from ambient the default wire heats at ~9000 K/s "
               "at 20 A and passes its damage temperature within ~0.1 s; more is not a gripper")

FINGER: dict[str, Limit] = {
    "L0_m": Limit(1 * MM, 200 * MM, "a finger link of 1 mm to 20 cm (thesis Table 2.2: 15-34 mm)", unit="m"),
    "L1_m": Limit(1 * MM, 200 * MM, "as L0_m", unit="m"),
    "L2_m": Limit(1 * MM, 200 * MM, "as L0_m", unit="m"),
    "L3_m": Limit(1 * MM, 200 * MM, "as L0_m", unit="m"),
    "t_m": Limit(0.5 * MM, 10 * MM, "printable flexures (thesis Table 2.1/5.2: ~2.1 mm); also below H_m", n=3,
                 unit="m"),
    "Lf_m": Limit(1 * MM, 50 * MM, "flexure lengths (thesis Table 2.1/5.2: 10-17 mm)", n=3, unit="m"),
    "H_m": Limit(2 * MM, 50 * MM, "link height (thesis: 10-11 mm)", unit="m"),
    "w_m": Limit(2 * MM, 50 * MM, "finger width (thesis: 15-18 mm)", unit="m"),
    "Hr_m": Limit(1 * MM, 50 * MM, "tendon-hole height; also above every t_i/2", unit="m"),
    "E_Pa": Limit(1e6, 1e10, "soft elastomers to stiff printed polymers (TPU 95A 25-80 MPa, PLA ~3.5 GPa; "
                  "the stability bench runs TPU x 100)", unit="Pa"),
    "rho_kg_m3": Limit(100.0, 3000.0, "printed polymers, foamed to filled (TPU: 1220)", unit="kg/m^3"),
    "alpha_rayleigh_per_s": Limit(0.0, 1e4, "mass-proportional damping (Table 4.1: 396); 0 = none", unit="1/s"),
    "beta_rayleigh_s": Limit(0.0, 0.1, "stiffness-proportional damping (Table 4.1: 1.9e-3); 0 = none", unit="s"),
    "g_m_s2": Limit(0.0, 100.0, "gravity, 0 (off) to ~10 g; larger loads fold the finger past any static "
                    "equilibrium", unit="m/s^2"),
    "relax_stiffness_ratio": Limit(0.0, 1000.0, "Maxwell-branch / relaxed stiffness (fit range 0.5-100); "
                                   "0 = elastic flexures"),
    "relax_time_s": Limit(1e-4, 1e10, "Maxwell relaxation time (default 1e6 s); below 0.1 ms the branch is "
                          "rigid-plastic on every sub-step", unit="s"),
    "relax_flow_angle_rad": Limit(0.0, 1.0, "Eyring flow angle (fit range 1e-5-0.3 rad); 0 = linear dashpot",
                                  unit="rad"),
    "contact_stiffness_Nm_per_rad": Limit(0.0, 1000.0, "stiffness of the joint stops at the contact angles (default "
                                          "10 N m/rad, ~200x the flexure); 0 = no contact", unit="N m/rad"),
    "contact_smoothing_rad": Limit(1e-4, 0.2, "width of the stops' smooth onset (default 0.01 rad)", lo_open=False,
                                   unit="rad"),
}

COIL: dict[str, Limit] = {
    "d_m": Limit(0.02 * MM, 1 * MM, "SMA wire diameters (Flexinol 0.025-0.51 mm; coil 2: 0.391 mm)", unit="m"),
    "D_m": Limit(0.1 * MM, 20 * MM, "mean coil diameter (eq. 3.14: 1.961 mm); also above d_m", unit="m"),
    "n_loops": Limit(2.0, 1000.0, "active loops of the doubled-back coil: at least one per half (Table 3.2: 68)"),
    "alpha_i_rad": Limit(0.0, math.pi / 4, "trained pitch angle (Table 3.2: 0.06 deg); Cho's spring formulas "
                         "(eq. 3.1-3.5) assume a small pitch", unit="rad"),
}

THERMAL: dict[str, Limit] = {
    "T_amb_K": Limit(C0 - 40.0, C0 + 80.0, "-40 to 80 degC air; also below Mf_K", unit="K"),
    "rho_kg_m3": Limit(1000.0, 20000.0, "wire density (NiTi: 6450, Table 4.2)", unit="kg/m^3"),
    "c_J_kgK": Limit(100.0, 2000.0, "specific heat (NiTi 450-840, fit range)", unit="J/(kg K)"),
    "h_W_m2K": Limit(0.1, 1e4, "convection coefficient: still air ~5-30, forced air to ~500, liquids to ~1e4 "
                     "(Table 4.2: 100)", lo_open=False, unit="W/(m^2 K)"),
    "convection": Limit(kind="choice", choices=("constant", "churchill_chu"), why="convection model (docs §3.1)"),
    "convection_scale": Limit(0.1, 10.0, "multiplier on the convection coefficient (fit range 0.5-1.5)"),
    "emissivity": Limit(0.0, 1.0, "a grey body: 0 (no radiation) to 1"),
    "resistance": Limit(kind="choice", choices=("constant", "phase"), why="resistance model (docs §3.1)"),
    "R_ohm": Limit(0.01, 1000.0, "wire resistance (Table 4.2: 3.8 ohm)", unit="ohm"),
    "resistivity_M_ohm_m": Limit(1e-8, 1e-5, "metal resistivities (NiTi martensite 80 micro-ohm cm)",
                                 unit="ohm m"),
    "resistivity_A_ohm_m": Limit(1e-8, 1e-5, "metal resistivities (NiTi austenite 100 micro-ohm cm)",
                                 unit="ohm m"),
    "latent_heat_J_kg": Limit(0.0, 1e5, "transformation latent heat (Dynalloy 24.2 J/g); 0 = off", unit="J/kg"),
}

KINETICS: dict[str, Limit] = {
    name: Limit(C0 - 100.0, C0 + 200.0, "NiTi transformation temperatures, -100 to 200 degC (Dynalloy HT: "
                "Af ~ 98 degC); ordered Mf < Ms <= Af, Mf <= As < Af, Mf above ambient", unit="K")
    for name in ("As_K", "Af_K", "Ms_K", "Mf_K")
}
KINETICS.update({
    "stress_shift_M_K_per_MPa": Limit(0.0, 1.0, "Clausius-Clapeyron shift of Ms, Mf per MPa of nominal coil shear "
                                      "stress (NiTi 0.17-0.35; default's fit 0.0325); 0 = stress-free",
                                      unit="K/MPa"),
    "stress_shift_A_K_per_MPa": Limit(0.0, 1.0, "as stress_shift_M_K_per_MPa, for As, Af (default's fit 0.0084)",
                                      unit="K/MPa"),
})

FORCE: dict[str, Limit] = {
    "model": Limit(kind="choice", choices=("thesis", "two_state"), why="force law (docs §3.3)"),
    "delta0_m": Limit(1 * MM, 200 * MM, "mounting stretch; the martensite curve is tabulated on 0-200 mm",
                      unit="m"),
    "k_N_m": Limit(10.0, 5000.0, "austenite coil stiffness (eq. 4.48: 257 N/m); stiffer coils of this wire "
                   "do not exist", unit="N/m"),
    "delta_max_m": Limit(1 * MM, 200 * MM, "deflection of the F_Au measurement (eq. 4.48: 90 mm)", unit="m"),
    "G_M_Pa": Limit(1e9, 1e11, "martensite shear modulus (Table 3.1: 6.98 GPa)", unit="Pa"),
    "nu": Limit(0.0, 0.5, "Poisson's ratio of an isotropic solid (Table 3.1: 0.33)", hi_open=True),
    "gamma_L": Limit(0.0, 0.2, "detwinning shear strain (Table 3.1: 0.05; fit range 0.02-0.12)"),
    "tau_Ms_cr_Pa": Limit(1e6, 1e9, "detwinning stresses (Table 3.1: 72.4 / 114 MPa); Ms below Mf",
                          unit="Pa"),
    "tau_Mf_cr_Pa": Limit(1e6, 1e9, "as tau_Ms_cr_Pa", unit="Pa"),
    "k_t_N_m": Limit(50.0, 1e7, "series stiffness of the tendon path (default's fit 2250 N/m; a 0.5 mm nylon "
                     "line of 20 cm ~2500 N/m, steel wire ~1e6 N/m); inf = rigid tendon", unit="N/m", inf_ok=True),
}

TASK: dict[str, Limit] = {
    "preset": Limit(kind="text", why="a built-in preset name or a YAML file (docs §7)"),
    "scene": Limit(kind="choice", choices=("full", "fast", "quasistatic"), why="model fidelity (docs §6)"),
    "dt_s": Limit(1e-4, 1.0, "control step: 0.1 ms (10 kHz PWM) to 1 s (the grip latencies are ~0.3-3 s); "
                  "the physics sub-steps at <= 5-10 ms either way", unit="s"),
    "I_max_A": Limit(0.0, CURRENT_LIMIT_A, CURRENT_WHY, lo_open=True, unit="A"),
    "T_max_C": Limit(0.0, 1000.0, "overheat threshold, above Af; default Af + 30 K; the observation ends at "
                     "1000 degC", kind="optional real", unit="degC"),
    "T_damage_C": Limit(0.0, 1000.0, "damage temperature, above T_max; default T_max + 100 K",
                        kind="optional real", unit="degC"),
    "t_hold_s": Limit(0.0, 60.0, "hold time of a cycle", lo_open=True, unit="s"),
    "n_cycles": Limit(1, 1000, "cycles per episode", kind="int"),
    "closed_fraction": Limit(0.0, 1.0, "stroke fractions, 0 < open < hold <= closed < 1", lo_open=True,
                             hi_open=True),
    "hold_fraction": Limit(0.0, 1.0, "as closed_fraction", lo_open=True, hi_open=True),
    "open_fraction": Limit(0.0, 1.0, "as closed_fraction", lo_open=True, hi_open=True),
    "stroke_reference_s": Limit(0.0, 60.0, "the stroke is simulated for this long at construction (5 s: the "
                                "elastic fingers settle in it)", lo_open=True, unit="s"),
    "max_episode_s": Limit(0.0, 3600.0, "episode time limit (the one time limit, any dt_s)", lo_open=True,
                           unit="s"),
    "action_repeat": Limit(1, 1000, "physics steps (dt_s each) per env step, one action held over them (the "
                           "decision interval is action_repeat * dt_s, at most t_hold_s: one cycle ends per "
                           "decision at most)", kind="int"),
    "release_interlock": Limit(kind="bool", why="the release command cuts the current (a hardware interlock): "
                               "the action is ignored while the finger opens, where the time-optimal current "
                               "is zero anyway (docs/controllers.md)"),
    "markov_observation": Limit(kind="bool", why="append the flexures' relaxation state, the cycles left and "
                                "the time left to the observation (then it holds the whole state)"),
}

_W = "per-second penalty weight; above 1e6 the reward loses the other terms to round-off"
REWARD: dict[str, Limit] = {
    "shaping_thermal_to": Limit(kind="choice", choices=("Af", "As"), why="the thermal shaping's warmth reaches 1 "
                                "at this nominal transformation temperature (As: the potential before issue 13)"),
    "time": Limit(0.0, 1e6, _W),
    "overheat": Limit(0.0, 1e6, _W),
    "not_held": Limit(0.0, 1e6, _W),
    "energy": Limit(0.0, 1e6, "penalty per joule of Joule heat"),
    "shaping": Limit(0.0, 1e6, "weight of the closure shaping potential; 0 = off"),
    "shaping_thermal": Limit(0.0, 1e6, "weight of the thermal shaping potential; 0 = off"),
    "damage": Limit(0.0, 1e6, "one-off damage penalty"),
    "shaping_gamma": Limit(0.0, 1.0, "the agent's discount factor (Ng et al. 1999); required when a shaping "
                           "weight is on", lo_open=True, kind="optional real"),
}

RANDOMIZATION: dict[str, Limit] = {
    "enabled": Limit(kind="bool", why="domain randomization on or off"),
    "convection_scale": Limit(0.1, 10.0, "multiplier range (low <= high) on the convection coefficient; every "
                              "corner must give a valid preset", n=2),
    "resistance_scale": Limit(0.1, 10.0, "multiplier range (low <= high) on the resistance; every corner must "
                              "give a valid preset", n=2),
    "T_amb_offset_K": Limit(-100.0, 100.0, "offset range (low <= high) on the ambient; every corner must keep "
                            "Mf above ambient", n=2, unit="K"),
    "transformation_offset_K": Limit(-100.0, 100.0, "offset range (low <= high) on As, Af, Ms, Mf; every corner "
                                     "must give a valid preset", n=2, unit="K"),
}

#: inputs of :func:`sma_grip_env.design.design_coil` / ``sma-grip coil-design`` (SI)
COIL_DESIGN: dict[str, Limit] = {
    "F_A_N": Limit(0.0, 1000.0, "actuator force of a single SMA coil (thesis: 10-30 N)", lo_open=True, unit="N"),
    "F_M_N": Limit(0.0, 1000.0, "as F_A_N, and below it", unit="N"),
    "stroke_m": Limit(0.0, 1.0, "a tendon stroke up to 1 m (thesis: 40-90 mm)", lo_open=True, unit="m"),
    "d_m": COIL["d_m"],
    "D_m": COIL["D_m"],
}

#: class name -> (label prefix of its messages, table)
TABLES: dict[str, tuple[str, dict[str, Limit]]] = {
    "FingerParams": ("FingerParams.", FINGER),
    "CoilParams": ("CoilParams.", COIL),
    "ThermalParams": ("ThermalParams.", THERMAL),
    "KineticsParams": ("KineticsParams.", KINETICS),
    "ForceParams": ("ForceParams.", FORCE),
    "TaskConfig": ("", TASK),
    "RewardWeights": ("reward.", REWARD),
    "Randomization": ("randomization.", RANDOMIZATION),
}

#: docs/model.md "Limits": (section title, key prefix in the table, table)
DOC_BLOCKS = (
    ("Finger (`finger.*`)", "finger.", FINGER),
    ("Coil (`coil.*`)", "coil.", COIL),
    ("Thermal (`thermal.*`)", "thermal.", THERMAL),
    ("Kinetics (`kinetics.*`)", "kinetics.", KINETICS),
    ("Force law (`force.*`)", "force.", FORCE),
    ("Env arguments", "", TASK),
    ("Reward weights (`reward=dict(...)`)", "reward.", REWARD),
    ("Randomization (`randomization=dict(...)`)", "randomization.", RANDOMIZATION),
    ("Coil design (`design_coil`, `sma-grip coil-design`)", "design_coil ", COIL_DESIGN),
)


def markdown_table() -> str:
    """The "Limits" table of docs/model.md: parameter, accepted values, why."""
    lines = ["| parameter | accepted | why |", "|---|---|---|"]
    for _title, prefix, table in DOC_BLOCKS:
        for name, lim in table.items():
            lines.append(f"| `{prefix}{name}` | {lim.describe()} | {lim.why.replace('|', '/')} |")
    return "\n".join(lines)
