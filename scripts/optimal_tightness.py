"""How tight is the optimal planner's bound? A search over a richer schedule family, started
from the planner's optimum, on one nominal episode (docs/controllers.md, "How tight").

The richer family: the planner's per-step currents of every cycle, with each cycle's
full-current pulse lengthened or shortened by up to ``shift_s`` (continuous: the last step
carries the Joule heat of its fraction, as in the planner; only for plans that are a pulse and
nothing else while gripping, the default env's), plus piecewise-constant offsets per
``block_s`` (100 ms) over the first ``close_s`` seconds of each cycle (from its grip command;
applied from the end of the pulse on) and over the last ``pre_window_s`` seconds of each
opening but the last (the pre-heat window, by the planned open latency after the release
command; not with ``release_interlock``), clipped to [0, I_max]. Zero shifts and offsets
replay the planner's schedule. A shorter pulse with a tail after it, extra current while
closing or holding, and a pre-heat at any level are candidates. The
objective is the episode's total cycle time as the env's bookkeeping measures it
(``envs.task.advance``), infeasible (T > T_max, finger below the hold threshold while
holding, or not finished) = +inf; ``scipy.optimize.differential_evolution`` (vectorized,
seeded with the planner's schedule) minimizes it. Single process; run it under ``nice``.

The pre-heat window's offsets range over +-``pre_max_A`` (default I_max: a full-current
pre-heat is a candidate; negative values clip to no current). ``--max-cpu-s`` caps the search's
CPU time (checked after each generation; the planning run before it is not counted).

    python scripts/optimal_tightness.py [--interlock] [--generations 20] [--popsize 24] [--max-cpu-s 1500]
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
    ap.add_argument("--max-offset-A", type=float, default=0.5, help="offset bound in the closing window (A)")
    ap.add_argument("--shift-s", type=float, default=0.04, help="bound of the pulse-length change per cycle (s)")
    ap.add_argument("--pre-max-A", type=float, default=None, help="offset bound in the pre-heat window (A; default I_max)")
    ap.add_argument("--max-cpu-s", type=float, default=None, help="stop the search after this much CPU time (s)")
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
    open_at = np.array([p.open_latency_s for p in plans])
    pulse_only = all(p.level == 0.0 and p.T_close_C is None and p.T_hold_C is None and p.t_on_s > 0 for p in plans)
    nb_s = n_cyc if (pulse_only and a.shift_s > 0) else 0
    n_x = nb_s + n_cyc * nb_c + (n_cyc - 1) * nb_o
    L = max(p.currents_A.size for p in plans) + int(np.ceil(max(a.shift_s, 0) / dt)) + 2
    base0 = np.zeros((n_cyc, L))
    for c, p in enumerate(plans):
        base0[c, :p.currents_A.size] = p.currents_A
    t_on0 = np.array([p.t_on_s for p in plans])
    kk = np.arange(L)

    def schedules(shift):
        """(B, n_cyc, L) per-step currents with the pulses changed by ``shift`` (B, n_cyc) s, and
        the first step after each pulse (B, n_cyc)."""
        B = shift.shape[0]
        base = np.repeat(base0[None], B, axis=0)
        t_on = t_on0[None, :] + shift
        if nb_s:
            t_max = np.maximum(t_on, t_on0[None, :])                       # steps the change can touch
            frac = np.clip(t_on[..., None] / dt - kk, 0.0, 1.0)            # share of each step under the pulse
            touched = kk < np.ceil(t_max[..., None] / dt - 1e-12)
            base = np.where(touched, I_max * np.sqrt(frac), base)
        return base, np.ceil(t_on / dt - 1e-12).astype(int)

    def total_time(X):
        X = np.atleast_2d(X)
        B = X.shape[0]
        shift = X[:, :nb_s] if nb_s else np.zeros((B, n_cyc))
        dc = X[:, nb_s:nb_s + n_cyc * nb_c].reshape(B, n_cyc, nb_c)
        do = X[:, nb_s + n_cyc * nb_c:].reshape(B, n_cyc - 1, nb_o) if nb_o else None
        base, k_end = schedules(shift)
        st = S.State(*(np.repeat(x, B, axis=0) for x in state0))
        book = tk.new_book(B, st.T_K)
        total = np.zeros(B)
        alive = np.ones(B, dtype=bool)
        finished = np.zeros(B, dtype=bool)
        fm = task.model.finger
        rows = np.arange(B)
        tie = np.zeros(B)         # minus the open crossings' position within their last step (the planner's tie-break)
        ex_prev = S.fg.tendon_excursion(S.fg.theta_from_q(st.q), fm)
        for _ in range(int(cfg.max_episode_s / dt)):
            cyc = np.minimum(book.cycle, n_cyc - 1)
            k = np.rint(book.t_cycle / dt).astype(int)
            cur = base[rows, cyc, np.minimum(k, L - 1)] * (k < L)
            grip = tk.grip_command(book.phase)
            blk = np.floor(book.t_cycle / a.block_s + 1e-9).astype(int)
            in_c = grip & (blk < nb_c) & (k >= k_end[rows, cyc])        # the closing window, after the pulse
            off = np.where(in_c, dc[rows, cyc, np.minimum(blk, nb_c - 1)], 0.0)
            if nb_o:
                # the pre-heat window: the last pre_window_s of the planned opening (not the last cycle)
                tp = book.t_phase - (open_at[cyc] - a.pre_window_s)
                ob = np.floor(tp / a.block_s + 1e-9).astype(int)
                in_w = (book.phase == tk.OPENING) & (cyc < n_cyc - 1) & (ob >= 0) & (ob < nb_o)
                off = np.where(in_w, do[rows, np.minimum(cyc, n_cyc - 2), np.clip(ob, 0, nb_o - 1)], off)
            cur = np.clip(cur + off, 0.0, I_max)
            if cfg.release_interlock:
                cur = np.where(grip, cur, 0.0)
            cur = np.where(alive, cur, 0.0)
            new, joule = S.step_with_energy(st, cur, dt, task.model)
            ex = S.fg.tendon_excursion(S.fg.theta_from_q(new.q), fm)
            holding = book.phase == tk.HOLDING
            book, _, _, term, done, m = tk.advance(book, st, new, joule, task, dt)
            total += np.where(done & alive, np.nan_to_num(m["cycle_time_s"]), 0.0)
            frac = (task.open_m - ex) / np.maximum(ex_prev - ex, 1e-15)
            tie -= np.where(done & alive, dt * np.clip(frac, 0.0, 1.0), 0.0)
            ex_prev = ex
            bad = (new.T_K > task.T_max_K) | (holding & (ex < task.hold_m))
            alive &= ~bad
            finished |= alive & term
            alive &= ~term
            st = new
            if not alive.any():
                break
        n_feasible[0] += int(finished.sum())
        return np.where(finished, total, np.inf), tie

    n_feasible, n_eval = [0], [0]
    x0 = np.zeros(n_x)
    t1 = time.process_time()
    check = float(total_time(x0[None])[0][0])
    pre_max = I_max if a.pre_max_A is None else a.pre_max_A
    span = np.array([a.shift_s] * nb_s + [a.max_offset_A] * (n_cyc * nb_c) + [pre_max] * (n_x - nb_s - n_cyc * nb_c))
    bounds = [(-s, s) for s in span]
    rng = np.random.default_rng(a.seed)
    pop = rng.uniform(-0.1, 0.1, size=(a.popsize, n_x)) * span
    pop[:, :nb_s] = rng.uniform(0.0, 0.25, size=(a.popsize, nb_s)) * a.shift_s   # longer pulses still close
    pop[0] = x0
    hist = []

    def f(XT):
        n_eval[0] += XT.shape[1]
        v, tie = total_time(XT.T)
        hist.append(float(np.min(v)))
        return np.where(np.isfinite(v), v + tie, 1e3)   # whole steps, then where the crossing lies in its step

    def budget(*_args, **_kw):
        print(f"generation {len(hist) - 1}: best of this generation {hist[-1]:.3f} s, best so far "
              f"{min(hist):.3f} s, {n_feasible[0] - 1} of {n_eval[0]} evaluations feasible, "
              f"{time.process_time() - t1:.0f} CPU-s", flush=True)
        return a.max_cpu_s is not None and time.process_time() - t1 > a.max_cpu_s

    res = differential_evolution(f, bounds, init=pop, maxiter=a.generations, seed=a.seed, polish=False,
                                 vectorized=True, updating="deferred", tol=0.0, callback=budget)
    n_de_feasible = n_feasible[0] - 1
    best = float(total_time(res.x[None])[0][0])            # the env's measure (whole steps) of DE's best
    gain = res.x if best < check else None
    out = {"interlock": a.interlock, "planned_total_s": planned, "planned_mean_s": planned / n_cyc,
           "replayed_total_s": check, "searched_total_s": best, "searched_mean_s": best / n_cyc,
           "gap_per_cycle_s": (planned - best) / n_cyc, "evaluations": n_eval[0], "generations": len(hist) - 1,
           "feasible_evaluations": n_de_feasible, "dimensions": n_x,
           "best_offsets_A": None if gain is None else np.round(gain, 4).tolist(),
           "plans": [{"t_on_s": p.t_on_s, "cycle_time_s": p.cycle_time_s, "pre_s": p.pre_s} for p in plans],
           "plan_cpu_s": plan_cpu_s, "search_cpu_s": time.process_time() - t1,
           "settings": {k: getattr(a, k) for k in ("generations", "popsize", "block_s", "close_s", "pre_window_s",
                                                   "max_offset_A", "pre_max_A", "shift_s", "max_cpu_s", "seed")}}
    print(json.dumps(out, indent=2))
    if a.json:
        with Outputs() as outs:
            outs.write_text(a.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
