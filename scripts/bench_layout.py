"""The two candidate forms of the per-env parameter layout, timed on the kernel's own work.

issue 15 item 1 asks for one named layout, a numba record (structured dtype) or generated
named tuples, measured. Both forms here feed the same compiled thermal control step
(:func:`sma_grip_env.physics.thermal.substeps_1`, four enthalpy sub-steps of the default
preset, the per-env physics that reads the parameters) for every env of a batch:

* ``columns``: the chosen form — a (fields, sets) float matrix (:data:`kernel.ENV`, one row
  per field, contiguous over the envs) read by the generated
  :func:`kernel._env_params` into ThermalK / KineticsK tuples;
* ``record``: a structured array (one record per env, fields by name) read by a record
  access per field (``r = Pe[e]; r.R_ohm``) into the same tuples;
* ``vector env``: the whole step of :class:`~sma_grip_env.envs.vector_env.SMAGripVectorEnv`
  at the same batch sizes, for scale.

Usage: ``.venv/bin/python scripts/bench_layout.py [--rounds 7]``; prints µs per env.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sma_grip_env.envs import kernel as K
from sma_grip_env.envs import task as tk
from sma_grip_env.envs.vector_env import SMAGripVectorEnv
from sma_grip_env.physics import thermal
from sma_grip_env.physics._jit import njit

TH, KIN = thermal.ThermalK, thermal.KineticsK
_TH_F = [f for f in TH._fields]
_KIN_F = list(KIN._fields)
RECORD = np.dtype([(f, "f8") for f in _TH_F + _KIN_F])


def to_records(Pe: np.ndarray) -> np.ndarray:
    th, kin = K.ENV.unpack(Pe)
    rec = np.empty(Pe.shape[1], dtype=RECORD)
    for f in _TH_F:
        rec[f] = getattr(th, f)
    for f in _KIN_F:
        rec[f] = getattr(kin, f)
    return rec


@njit
def _record_set(R, e):
    r = R[e]
    return (thermal.ThermalK((r.T_amb_K,), (r.heat_capacity_J_K,), (r.latent_heat_J,), (r.d_m,), (r.surface_area_m2,),
                             (r.h_W_m2K,), (r.convection_scale,), (r.emissivity,), (r.R_ohm,), (r.R_M_ohm,),
                             (r.R_A_ohm,), int(r.convection), int(r.resistance)),
            thermal.KineticsK((r.As_K,), (r.Af_K,), (r.Ms_K,), (r.Mf_K,), (r.stress_shift_M_K_per_N,),
                              (r.stress_shift_A_K_per_N,)))


@njit
def _run_columns(Pe, T, xi, cur, h, n_sub, linear, out):
    for e in range(T.shape[0]):
        th, kin = K._env_params(Pe, e)
        out[e] = thermal.substeps_1(th, kin, 0, T[e], xi[e], cur[e], h, n_sub, 0.0, 0.0, linear)[0]


@njit
def _run_record(R, T, xi, cur, h, n_sub, linear, out):
    for e in range(T.shape[0]):
        th, kin = _record_set(R, e)
        out[e] = thermal.substeps_1(th, kin, 0, T[e], xi[e], cur[e], h, n_sub, 0.0, 0.0, linear)[0]


def _best(fn, rounds):
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    a = ap.parse_args(argv)
    task = tk.compile_task(tk.TaskConfig.from_kwargs(randomization=True))
    for B in (64, 1024):
        venv = SMAGripVectorEnv(num_envs=B, randomization=True)
        venv.reset(seed=0)
        Pe = venv._Pe.copy()
        R = to_records(Pe)
        rng = np.random.default_rng(0)
        T = rng.uniform(300.0, 360.0, B)
        xi = rng.uniform(0.0, 1.0, B)
        cur = rng.uniform(0.0, 2.5, B)
        out_c, out_r = np.empty(B), np.empty(B)
        args = (T, xi, cur, 0.005, 4, task.model.linear_thermal)
        _run_columns(Pe, *args, out_c)
        _run_record(R, *args, out_r)
        assert np.array_equal(out_c, out_r)  # the same numbers either way
        reps = max(1, 20000 // B)

        def cols():
            for _ in range(reps):
                _run_columns(Pe, *args, out_c)

        def recs():
            for _ in range(reps):
                _run_record(R, *args, out_r)

        acts = np.zeros((B, 1), dtype=np.float32)

        def vstep():
            for _ in range(max(1, reps // 10)):
                venv.step(acts)

        tc = _best(cols, a.rounds) / (reps * B) * 1e6
        tr = _best(recs, a.rounds) / (reps * B) * 1e6
        tv = _best(vstep, a.rounds) / (max(1, reps // 10) * B) * 1e6
        print(f"{B:5d} envs: thermal step + parameter read  columns {tc:.3f} us/env  record {tr:.3f} us/env  "
              f"(record/columns {tr / tc:.3f});  whole vector env step {tv:.3f} us/env")


if __name__ == "__main__":
    main()
