"""Accuracy benchmark, command line: ``sma-grip bench accuracy`` / ``python -m
sma_grip_env.bench.accuracy`` (see :mod:`sma_grip_env.bench.accuracy`)."""

from __future__ import annotations

import time
from typing import Sequence

from ...cli import _Parser
from ...outputs import Outputs
from .analysis import check_targets, summarize
from .plots import plot_pareto, plot_work_precision
from .report import load_summary, markdown_duels, markdown_targets, report, write_csv
from .running import PRESETS, cost_duel, reference_floor, run, standard_profiles

def main(argv: Sequence[str] | None = None) -> int:
    ap = _Parser(prog="sma-grip bench accuracy",
                                 description="accuracy benchmark: error vs the reference mode and cost, per "
                                             "scene x integrator x control dt")
    ap.add_argument("--quick", action="store_true", help="fewer methods, dts and profiles (~1 min)")
    ap.add_argument("--presets", default=",".join(PRESETS), help="comma-separated presets (default: thesis,default)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random profile")
    ap.add_argument("--out", default="runs/bench", help="output directory")
    ap.add_argument("--cost-rounds", type=int, default=None,
                    help="paired timing rounds of every method at the env's dt 20 ms (default 15, --quick 3; 0: off)")
    ap.add_argument("--duel-rounds", type=int, default=41,
                    help="paired rounds of the no_coriolis vs full cost duel (0: off; off with --quick)")
    ap.add_argument("--duel-only", action="store_true",
                    help="only run the no_coriolis vs full cost duel: OUT/cost_duel.csv, OUT/cost_duel.md")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--no-floor", action="store_true", help="skip the reference error-floor check")
    ap.add_argument("--replot", action="store_true", help="only redraw the plots from OUT/accuracy_summary.csv")
    args = ap.parse_args(argv)
    presets = [p.strip() for p in args.presets.split(",") if p.strip()]
    out = Outputs.check_dir(args.out, "--out")   # before the work; every file written at the end, or none
    if args.replot:
        summary = load_summary(out / "accuracy_summary.csv")
        with Outputs() as o:
            plot_work_precision(summary, o.path(out / "work_precision.png"))
            plot_pareto(summary, o.path(out / "pareto_dt20ms.png"))
        print(f"wrote {out / 'work_precision.png'}, {out / 'pareto_dt20ms.png'}")
        return 0
    t0 = time.perf_counter()
    duels = []
    if args.duel_only or (args.duel_rounds and not args.quick):
        duels = [cost_duel(p, rounds=args.duel_rounds, seed=args.seed) for p in presets]
        with Outputs() as o:
            write_csv(duels, o.path(out / "cost_duel.csv"))
            o.write_text(out / "cost_duel.md", "# Cost duel: no_coriolis vs full at dt 20 ms (paired rounds)\n\n"
                         + markdown_duels(duels) + "\n")
        print(markdown_duels(duels))
        if args.duel_only:
            return 0
    rows, refs = run(presets, quick=args.quick, seed=args.seed, cost_rounds=args.cost_rounds)
    summary = summarize(rows, {k[1]: v for k, v in refs.items() if k[0] == "cost"})
    floors = None
    if not (args.quick or args.no_floor):
        bp = standard_profiles(args.seed)["experiment_1.7A_3s"]
        floors = {f"{p} / {bp.name}": reference_floor(p, bp) for p in presets}
    text = report(rows, summary, floors, standard_profiles(args.seed))
    if duels:
        text += "\n## Cost duel: no_coriolis vs full at dt 20 ms (paired rounds)\n\n" + markdown_duels(duels) + "\n"
    with Outputs() as o:
        write_csv([r.flat() for r in rows], o.path(out / "accuracy.csv"))
        write_csv(summary, o.path(out / "accuracy_summary.csv"))
        if not args.no_plot:
            plot_work_precision(summary, o.path(out / "work_precision.png"))
            plot_pareto(summary, o.path(out / "pareto_dt20ms.png"))
        o.write_text(out / "accuracy.md", text + "\n")
    print(markdown_targets(check_targets(summary)))
    print(f"wrote {out / 'accuracy.csv'}, {out / 'accuracy_summary.csv'}, {out / 'accuracy.md'}"
          + ("" if args.no_plot else f", {out / 'work_precision.png'}, {out / 'pareto_dt20ms.png'}")
          + f" in {time.perf_counter() - t0:.0f} s")
    return 0
