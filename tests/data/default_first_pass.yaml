# The calibrated default of the first fidelity pass (commit 40b7bab): rigid tendon, no contact
# stops, stress-free transformation temperatures and the first fit's values. The trajectories
# of tests/data/env_reference.npz were recorded with it (scripts/record_env_reference.py), so
# the equivalence tests replay them on this preset: the physics of these terms is the same
# code as today's default, with the second-pass terms off.
base: default
thermal: {c_J_kgK: 462.0, convection_scale: 0.567}
finger: {E_Pa: 49.4e+6, relax_stiffness_ratio: 2.77, relax_flow_angle_rad: 0.0185, contact_stiffness_Nm_per_rad: 0.0}
force: {tau_Ms_cr_Pa: 109.0e+6, tau_Mf_cr_Pa: 118.0e+6, gamma_L: 0.0575, k_t_N_m: .inf}
kinetics: {stress_shift_M_K_per_MPa: 0.0, stress_shift_A_K_per_MPa: 0.0}
