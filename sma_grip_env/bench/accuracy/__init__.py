"""Accuracy benchmark: error against the reference mode, and cost, per scene x integrator x dt.

For every preset (``thesis``, ``default``), standard current profile (:func:`standard_profiles`),
method (a :class:`Method`: a scene with its integrator and sub-step cap, :func:`methods`)
and control step dt, the fixed-step simulator is run from the preset's initial state and
compared with the reference mode of the *full* model (scipy ``solve_ivp``, LSODA,
rtol 1e-11, atol 1e-11, switching exactly at the profile's switch times; computed once per
preset and profile and reused by every method and dt):

* state errors, at the method's own output times t_k = k dt: max |dT| (K), max |dtheta|
  over the three joints (deg), max |dF| of the tendon force (N);
* task-metric errors of one grip cycle (:func:`grip_cycle`, thresholds of the env task of
  the preset): close latency, open latency, cycle time (s, and relative);
* cost: wall time per simulated second and control steps per wall second of the compiled
  step kernel (:func:`run_kernel`: the kernel of :func:`sma_grip_env.system.step` driven
  from compiled code, so Python overhead of the env wrapper is not counted; that overhead
  is the same for every method and is measured by ``bench speed``).

Every switch time of the standard profiles lies on the 50 ms grid, so every control dt of
the benchmark (1, 5, 10, 20, 50 ms) samples the current exactly: the errors are those of
the integration (sub-stepping, splitting, the integrator, the scene's simplifications),
not of the input sampling.

Run ``python -m sma_grip_env.bench.accuracy [--quick] [--out runs/bench]``: writes
``accuracy.csv`` (one row per preset x profile x method x dt), ``accuracy_summary.csv``
(aggregated over the profiles: max error, total cost), ``work_precision.png`` and
``pareto_dt20ms.png`` (the methods at the env's dt) and ``accuracy.md`` (the tables of
docs/benchmarks.md). ``--replot`` redraws the two plots from an earlier ``accuracy_summary.csv``.

The package: :mod:`.running` (profiles, methods, runs, metrics, :func:`run`),
:mod:`.analysis` (aggregation, Pareto fronts, targets), :mod:`.report` (CSV and markdown),
:mod:`.plots` (matplotlib) and :mod:`.command` (the command line); their names are
re-exported here.
"""

from .analysis import (SUMMARY_ERRORS, _cost_order, _dominates, check_targets, dominators, mark_pareto,  # noqa: F401
                       pareto_mask, summarize)
from .command import main  # noqa: F401
from .plots import plot_pareto, plot_work_precision  # noqa: F401
from .report import (_fmt, _sci, load_summary, markdown_ablation, markdown_costs, markdown_default,  # noqa: F401
                     markdown_duels, markdown_pareto, markdown_summary, markdown_targets, report, write_csv)
from .running import *  # noqa: F401,F403
from .running import _crossing, _drive, _full, _h_ms, _trajectory  # noqa: F401
