"""Generic fixed-step integrators for y' = f(t, y, *args); they know nothing about SMAs."""

from .fixed_step import METHODS, Integrator, euler_step, implicit_euler_step, lu_solve_small, rk4_step, ros2_step, ros2_step_fused, \
    ros2_step_from_stage_into, ros2_step_w, ros2_step_w_into, step_by_method

STEPPERS = METHODS  # names of the available methods

__all__ = ["METHODS", "Integrator", "STEPPERS", "euler_step", "rk4_step", "ros2_step", "ros2_step_fused", "ros2_step_w", "ros2_step_w_into", "ros2_step_from_stage_into", "implicit_euler_step", "lu_solve_small",
           "step_by_method"]
