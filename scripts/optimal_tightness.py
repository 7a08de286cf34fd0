"""How tight is the optimal planner's bound? A search over a richer schedule family, started
from the planner's optimum, on one nominal episode (docs/controllers.md, "How tight").

The richer family: the planner's per-step currents of every cycle plus piecewise-constant
offsets per ``block_s`` (100 ms) over the first ``close_s`` seconds of each cycle (from its
grip command) and over the last ``pre_window_s`` seconds of each opening but the last (the
pre-heat window, by the planned open latency after the release command; not with
``release_interlock``), clipped to [0, I_max]. Offsets 0 replay the planner's schedule. The
objective is the episode's total cycle time as the env's bookkeeping measures it
(``envs.task.advance``), infeasible (T > T_max, finger below the hold threshold while
holding, or not finished) = +inf; ``scipy.optimize.differential_evolution`` (vectorized,
seeded with the planner's schedule) minimizes it. Single process; run it under ``nice``.

    python scripts/optimal_tightness.py [--interlock] [--generations 20] [--popsize 24]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--interlock", action="store_true", help="release_interlock=True (no current while releasing)")
    ap.add_argument("--generations", type=int, default=20)
    ap.add_argument("--popsize", type=int, default=24, help="population size (absolute)")
    ap.add_argument("--block-s", type=float, default=0.1)
    ap.add_argument("--close-s", type=float, default=1.6, help="offset window from each grip command (s)")
    ap.add_argument("--pre-window-s", type=float, default=1.0, help="offset window at the end of each opening (s)")
    ap.add_argument("--max-offset-A", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="write the result here")
    a = ap.parse_args(argv)
    from sma_grip_env.outputs import Outputs

    Outputs.check_file(a.json, "--json")   # before the work

    from scipy.optimize import differential_evolution

    from sma_grip_env import evaluation as ev
    from sma_grip_env import system as S
    from sma_grip_env.controllers.optimal import OptimalController
    from sma_grip_env.envs import task as tk
    from sma_grip_env.envs.grip_env import SMAGripEnv

    kw = {k: v for k, v in ev.env_kwargs_for("default", release_interlock=a.interlock).items() if k != "preset"}
    env = SMAGripEnv(**kw)
    env.reset(seed=0)
    task = env.task
    state0 = S.State(*(np.array(x[:1], dtype=float) for x in env.state))
    t0 = time.process_time()
    ctrl = OptimalController()
    run = ev.run_episodes(ctrl, episodes=1, seed=0, env_kwargs=ev.env_kwargs_for("default", release_interlock=a.interlock),
                          record_trace=False)
    plan_cpu_s = time.process_time() - t0
    plans = ctrl.plans[:task.config.n_cycles]
    planned = float(np.sum([p.cycle_time_s for p in plans]))
    cfg = task.config
    dt, I_max, n_cyc = float(cfg.dt_s), float(cfg.I_max_A), int(cfg.n_cycles)
    nb_c = int(round(a.close_s / a.block_s))
    nb_o = 0 if a.interlock else int(round(a.pre_window_s / a.block_s))
    sched = [p.currents_A for p in plans]
    open_at = [p.open_latency_s for p in plans]
    n_x = n_cyc * nb_c + (n_cyc - 1) * nb_o

    def total_time(X):
        X = np.atleast_2d(X)
        B = X.shape[0]
        dc = X[:, :n_cyc * nb_c].reshape(B, n_cyc, nb_c)
        do = X[:, n_cyc * nb_c:].reshape(B, n_cyc - 1, nb_o) if nb_o else None
        st = S.State(*(np.repeat(x, B, axis=0) for x in state0))
        book = tk.new_book(B, st.T_K)
        total = np.zeros(B)
        alive = np.ones(B, dtype=bool)
        finished = np.zeros(B, dtype=bool)
        fm = task.model.finger
        rows = np.arange(B)
        for _ in range(int(cfg.max_episode_s / dt)):
            cyc = np.minimum(book.cycle, n_cyc - 1)
            k = np.rint(book.t_cycle / dt).astype(int)
            base = np.array([sched[c][j] if j < sched[c].size else 0.0 for c, j in zip(cyc, k)])
            grip = tk.grip_command(book.phase)
            blk = np.floor(book.t_cycle / a.block_s + 1e-9).astype(int)
            off = np.where(grip & (blk < nb_c), dc[rows, cyc, np.minimum(blk, nb_c - 1)], 0.0)
            if nb_o:
                # the pre-heat window: the last pre_window_s of the planned opening (not the last cycle)
                tp = book.t_phase - (np.array(open_at)[cyc] - a.pre_window_s)
                ob = np.floor(tp / a.block_s + 1e-9).astype(int)
                in_w = (book.phase == tk.OPENING) & (cyc < n_cyc - 1) & (ob >= 0) & (ob < nb_o)
                off = np.where(in_w, do[rows, np.minimum(cyc, n_cyc - 2), np.clip(ob, 0, nb_o - 1)], off)
            cur = np.clip(base + off, 0.0, I_max)
            if cfg.release_interlock:
                cur = np.where(grip, cur, 0.0)
            cur = np.where(alive, cur, 0.0)
            new, joule = S.step_with_energy(st, cur, dt, task.model)
            ex = S.fg.tendon_excursion(S.fg.theta_from_q(new.q), fm)
            holding = book.phase == tk.HOLDING
            book, _, _, term, done, m = tk.advance(book, st, new, joule, task, dt)
            total += np.where(done & alive, np.nan_to_num(m["cycle_time_s"]), 0.0)
            bad = (new.T_K > task.T_max_K) | (holding & (ex < task.hold_m))
            alive &= ~bad
            finished |= alive & term
            alive &= ~term
            st = new
            if not alive.any():
                break
        return np.where(finished, total, np.inf)

    x0 = np.zeros(n_x)
    t1 = time.process_time()
    check = float(total_time(x0[None])[0])
    bounds = [(-a.max_offset_A, a.max_offset_A)] * n_x
    rng = np.random.default_rng(a.seed)
    pop = rng.uniform(-0.1 * a.max_offset_A, 0.1 * a.max_offset_A, size=(a.popsize, n_x))
    pop[0] = x0
    hist = []

    def f(XT):
        v = total_time(XT.T)
        hist.append(float(np.min(v)))
        return np.where(np.isfinite(v), v, 1e3)

    res = differential_evolution(f, bounds, init=pop, maxiter=a.generations, seed=a.seed, polish=False,
                                 vectorized=True, updating="deferred", tol=0.0)
    best = float(res.fun)
    out = {"interlock": a.interlock, "planned_total_s": planned, "planned_mean_s": planned / n_cyc,
           "replayed_total_s": check, "searched_total_s": best, "searched_mean_s": best / n_cyc,
           "gap_per_cycle_s": (planned - best) / n_cyc, "evaluations": int(res.nfev),
           "plan_cpu_s": plan_cpu_s, "search_cpu_s": time.process_time() - t1,
           "settings": {k: getattr(a, k) for k in ("generations", "popsize", "block_s", "close_s", "pre_window_s",
                                                   "max_offset_A", "seed")}}
    print(json.dumps(out, indent=2))
    if a.json:
        with Outputs() as outs:
            outs.write_text(a.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
