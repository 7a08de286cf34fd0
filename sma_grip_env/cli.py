"""The ``sma-grip`` command-line tool (also ``python -m sma_grip_env``).

Subcommands live in a registry: each is one ``cmd_*`` function decorated with
:func:`command`, which names it, gives its help line and the function that adds its
arguments. To add a subcommand (``evaluate``, ``bench``, ``calibrate``, ...)::

    def _evaluate_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--episodes", type=positive_int, default=10)

    @command("evaluate", "evaluate a controller on the environment", _evaluate_args)
    def cmd_evaluate(args: argparse.Namespace) -> int:
        ...
        return 0

User mistakes (bad flags, non-finite numbers, unknown presets or scenes, unreadable or
malformed input files, invalid parameters) end with exit code 2 and one line
``sma-grip: error: ...`` on stderr: raise :class:`CLIError`, or let the library raise
:class:`~sma_grip_env.params.ParameterError` / ``ValueError``; :func:`main` reports it.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from .outputs import OutputError, Outputs

PROG = "sma-grip"
EXIT_USAGE = 2

__all__ = ["main", "build_parser", "command", "COMMANDS", "Command", "CLIError", "finite_float", "positive_float",
           "nonnegative_float", "positive_int", "float_triple"]


class CLIError(Exception):
    """A user mistake found by a subcommand: reported on one line, exit code 2."""


def _one_line(message: object) -> str:
    return " ".join(str(message).split())


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are a single ``sma-grip: error: ...`` line (exit code 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        hint = f" (see '{self.prog} --help')"
        self.exit(EXIT_USAGE, f"{PROG}: error: {_one_line(message)}{hint}\n")


# --------------------------------------------------------------------------- argument types

def finite_float(text: str) -> float:
    """argparse type: a finite float (rejects nan, inf)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    v = finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def nonnegative_float(text: str) -> float:
    """argparse type: a finite float >= 0."""
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def _int_at_least(text: str, lo: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < lo:
        raise argparse.ArgumentTypeError(f"must be >= {lo}, got {text!r}")
    return v


def nonnegative_int(text: str) -> int:
    """argparse type: an integer >= 0 (e.g. a seed)."""
    return _int_at_least(text, 0)


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _int_at_least(text, 1)


def float_triple(text: str) -> tuple[float, float, float]:
    """argparse type: three comma-separated finite numbers > 0 (e.g. joint angles)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 3 or not all(parts):
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers like 86.66,106.68,76.66, got {text!r}")
    values = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, {p!r} is not a number") from None
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"each value must be finite and > 0, got {p!r}")
        values.append(v)
    return tuple(values)  # type: ignore[return-value]


# --------------------------------------------------------------------------- registry

@dataclass(frozen=True)
class Command:
    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


COMMANDS: dict[str, Command] = {}


def command(name: str, help: str, add_arguments: Callable[[argparse.ArgumentParser], None]):
    """Register the decorated ``run(args) -> exit code`` function as subcommand ``name``."""

    def register(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
        if name in COMMANDS:
            raise RuntimeError(f"subcommand {name!r} registered twice")
        COMMANDS[name] = Command(name, help, add_arguments, run)
        return run

    return register


def _load_preset(name_or_path: str):
    from .params import load_preset

    return load_preset(name_or_path)


# --------------------------------------------------------------------------- simulate

def _simulate_args(p: argparse.ArgumentParser) -> None:
    from .params import PRESETS
    from .system import SCENES

    p.add_argument("--preset", default="default", metavar="NAME|FILE.yaml",
                   help=f"built-in preset ({', '.join(PRESETS)}) or a YAML override file (default: %(default)s)")
    p.add_argument("--scene", default="full", choices=sorted(SCENES), help="model fidelity (default: %(default)s)")
    g = p.add_argument_group("current input (a pulse from t = 0, or --profile)")
    g.add_argument("--current", type=nonnegative_float, metavar="AMPS", help="pulse current [A]")
    g.add_argument("--on-time", type=nonnegative_float, metavar="S", help="pulse length [s]")
    g.add_argument("--profile", type=Path, metavar="FILE.csv",
                   help="piecewise-constant current, CSV with columns time_s,current_A (first time 0)")
    p.add_argument("--duration", type=nonnegative_float, required=True, metavar="S", help="simulated time [s]")
    p.add_argument("--dt", type=positive_float, default=0.01, metavar="S",
                   help="output/control step [s]; one row per dt from t = 0 (default: %(default)s)")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.csv", help="CSV to write")
    p.add_argument("--reference", action="store_true",
                   help="high-accuracy reference integration (solve_ivp LSODA; slow)")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="also write a plot of the run (PNG; .pdf and .svg also work)")


def _read_profile(path: Path):
    from .simulate import CurrentProfile

    try:
        return CurrentProfile.from_csv(path)
    except (csv.Error, UnicodeDecodeError) as exc:
        raise CLIError(f"profile {str(path)!r} is not a readable CSV: {exc}") from None


@command("simulate", "simulate the finger under a current pulse or profile, write a CSV (and a plot)",
         _simulate_args)
def cmd_simulate(args: argparse.Namespace) -> int:
    from .simulate import CurrentProfile, simulate

    pulse_given = args.current is not None or args.on_time is not None
    if args.profile is not None and pulse_given:
        raise CLIError("--profile cannot be combined with --current/--on-time")
    if args.profile is None:
        if args.current is None or args.on_time is None:
            raise CLIError("give --current and --on-time (a pulse from t = 0), or --profile FILE.csv")
        profile = CurrentProfile.pulse(args.current, args.on_time)
    else:
        profile = _read_profile(args.profile)
    preset = _load_preset(args.preset)  # fail on a bad preset before a long run
    Outputs.check_file(args.out, "--out")
    Outputs.check_file(args.plot, "--plot")
    if args.plot is not None:
        _plot_format(args.plot)

    result = simulate(preset, profile, duration_s=args.duration, dt_s=args.dt, scene=args.scene,
                      reference=args.reference)
    cols = result.columns
    summary = (f"wrote {len(cols['time_s'])} rows to {args.out} (preset {preset.name}, scene {args.scene}): "
               f"final tendon force {cols['tendon_force_N'][-1]:.4g} N, "
               f"peak temperature {max(cols['temperature_C']):.4g} °C")
    with Outputs() as out:  # both files or neither
        result.write_csv(out.path(args.out))
        if args.plot is not None:
            _plot_run(cols, preset, out.path(args.plot), fmt=_plot_format(args.plot))
            summary += f"; plot {args.plot}"
    print(summary)
    return 0


PLOT_FORMATS = ("png", "pdf", "svg")


def _plot_format(path: Path) -> str:
    """Image format from the file name (no suffix: PNG); an explicit format, so that
    matplotlib never appends a suffix of its own to the given path."""
    fmt = path.suffix[1:].lower() or "png"
    if fmt not in PLOT_FORMATS:
        raise CLIError(f"--plot {str(path)!r}: unsupported image type {fmt!r} (use .png, .pdf or .svg)")
    return fmt


def _plot_run(cols: dict, preset: Any, path: Path, fmt: str | None = None) -> None:
    """Stacked panels against time: current, temperature (+ As/Af/Ms/Mf), xi, force, angles."""
    from .plotting import agg_figure, mark_transformation_temperatures

    t = cols["time_s"]
    fig = agg_figure((9, 11))
    axes = fig.subplots(5, 1, sharex=True)
    axes[0].plot(t, cols["current_A"], drawstyle="steps-post")
    axes[0].set_ylabel("current [A]")

    axes[1].plot(t, cols["temperature_C"], color="black", label="wire")
    mark_transformation_temperatures(axes[1], preset.params.kinetics)
    axes[1].set_ylabel("temperature [°C]")
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")

    axes[2].plot(t, cols["austenite_fraction"], color="tab:purple")
    axes[2].set_ylim(-0.05, 1.05)
    axes[2].set_ylabel("austenite fraction")

    axes[3].plot(t, cols["tendon_force_N"], color="tab:green")
    axes[3].set_ylabel("tendon force [N]")

    for j in (1, 2, 3):
        axes[4].plot(t, cols[f"theta{j}_deg"], label=f"θ{j}")
    axes[4].set_ylabel("joint angle [deg]")
    axes[4].set_xlabel("time [s]")
    axes[4].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"sma-grip simulate — preset {preset.name}")
    fig.savefig(path, dpi=100, format=fmt or _plot_format(path))


# --------------------------------------------------------------------------- design

def _design_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force", type=positive_float, required=True, metavar="N", help="actuator (tendon) force [N]")
    p.add_argument("--height", type=positive_float, required=True, metavar="MM", help="link height H [mm]")
    p.add_argument("--width", type=positive_float, required=True, metavar="MM", help="flexure width w [mm]")
    p.add_argument("--hole-height", type=positive_float, required=True, metavar="MM",
                   help="tendon routing-hole height H_r [mm]")
    p.add_argument("--offset", type=nonnegative_float, default=0.0, metavar="MM",
                   help="flexure length offset of eq. 5.1 [mm] (chapter 2: 0, chapter 5: 0.5; default: %(default)s)")
    p.add_argument("--angles", type=float_triple, required=True, metavar="DEG,DEG,DEG",
                   help="design joint angles theta_1..3 [deg], e.g. 86.66,106.68,76.66")
    p.add_argument("--modulus", type=positive_float, default=78.7e6, metavar="PA",
                   help="flexure modulus E [Pa] (default: TPU 95A, %(default)g)")
    p.add_argument("--moment-arm", choices=("distal", "per_joint"), default="distal",
                   help="thickness that sets the tendon moment arm (default: %(default)s)")
    p.add_argument("--json", action="store_true", help='print {"t_mm": [...], "Lf_mm": [...]} only')


@command("design", "flexure thicknesses and lengths for a design pose (thesis section 2.3, eq. 5.1)", _design_args)
def cmd_design(args: argparse.Namespace) -> int:
    from .design import design_flexures

    mm = 1e-3
    d = design_flexures(args.force, args.height * mm, args.width * mm, args.hole_height * mm,
                        [math.radians(a) for a in args.angles], E_Pa=args.modulus, offset_m=args.offset * mm,
                        moment_arm=args.moment_arm)
    t_mm = [float(v) / mm for v in d.t_m]
    lf_mm = [float(v) / mm for v in d.Lf_m]
    if args.json:
        print(json.dumps({"t_mm": t_mm, "Lf_mm": lf_mm}))
        return 0
    w = args.width * mm
    print(f"flexure design: F = {args.force:g} N, H = {args.height:g} mm, w = {args.width:g} mm, "
          f"H_r = {args.hole_height:g} mm, offset = {args.offset:g} mm, E = {args.modulus:g} Pa "
          f"({d.iterations} iterations)")
    print(f"{'joint':>5}  {'theta_deg':>10}  {'t_mm':>9}  {'Lf_mm':>9}  {'K_Nmm_rad':>10}")
    for j, (a, t, lf) in enumerate(zip(args.angles, t_mm, lf_mm), start=1):
        k_nmm = args.modulus * w * (t * mm) ** 3 / (12 * lf * mm) * 1e3  # eq. 2.46-2.47, N mm/rad
        print(f"{j:>5}  {a:>10.4f}  {t:>9.4f}  {lf:>9.4f}  {k_nmm:>10.4f}")
    return 0


# --------------------------------------------------------------------------- coil-design

def _coil_design_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force-austenite", type=positive_float, required=True, metavar="N",
                   help="force at the short (austenite) end of the stroke [N]")
    p.add_argument("--force-martensite", type=nonnegative_float, required=True, metavar="N",
                   help="force at the long (martensite) end of the stroke [N]")
    p.add_argument("--stroke", type=positive_float, required=True, metavar="MM", help="stroke [mm]")
    p.add_argument("--wire-diameter", type=positive_float, required=True, metavar="MM", help="wire diameter d [mm]")
    p.add_argument("--coil-diameter", type=positive_float, required=True, metavar="MM",
                   help="mean coil diameter D [mm]")
    p.add_argument("--pitch", type=finite_float, default=0.1, metavar="DEG",
                   help="initial (trained) pitch angle alpha_i [deg] (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="print the result as JSON only")


@command("coil-design", "SMA coil pitch angles, loops and trained length (Cho method, thesis section 3.1.2)",
         _coil_design_args)
def cmd_coil_design(args: argparse.Namespace) -> int:
    from .design import design_coil

    mm = 1e-3
    c = design_coil(args.force_austenite, args.force_martensite, args.stroke * mm, args.wire_diameter * mm,
                    args.coil_diameter * mm, math.radians(args.pitch))
    out = {
        "alpha_Af_deg": math.degrees(c.alpha_Af_rad),
        "alpha_Mf_deg": math.degrees(c.alpha_Mf_rad),
        "n_loops": float(c.n_loops),
        "n_loops_rounded": int(c.n_loops_rounded),
        "trained_length_mm": float(c.trained_length_m) / mm,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"coil design: F_A = {args.force_austenite:g} N, F_M = {args.force_martensite:g} N, "
          f"stroke = {args.stroke:g} mm, d = {args.wire_diameter:g} mm, D = {args.coil_diameter:g} mm, "
          f"alpha_i = {args.pitch:g} deg")
    print(f"  alpha_Af           {out['alpha_Af_deg']:10.4f} deg")
    print(f"  alpha_Mf           {out['alpha_Mf_deg']:10.4f} deg")
    print(f"  loops              {out['n_loops']:10.4f} -> {out['n_loops_rounded']}")
    print(f"  trained length     {out['trained_length_mm']:10.4f} mm "
          f"({float(c.trained_length_unrounded_m) / mm:.4f} mm with unrounded loops)")
    return 0


# --------------------------------------------------------------------------- presets

def _presets_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", metavar="NAME|FILE.yaml", help="one preset (default: every built-in preset)")
    p.add_argument("--markdown", action="store_true", help="print Markdown tables (for the docs)")


def _fmt_value(v: Any) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float, tuple)):
        return str(v)
    if isinstance(v, tuple):
        return "(" + ", ".join(_fmt_value(x) for x in v) + ")"
    return f"{v:.10g}"


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


@command("presets", "print the parameter table (value, description, source, status) of presets", _presets_args)
def cmd_presets(args: argparse.Namespace) -> int:
    from .params import PRESETS

    presets = [_load_preset(args.preset)] if args.preset else list(PRESETS.values())
    header = ("key", "value", "description", "source", "status")
    blocks = []
    for pre in presets:
        rows = [(k, _fmt_value(v), d, s, st) for k, v, d, s, st in pre.table()]
        if args.markdown:
            lines = [f"### Preset `{pre.name}`", "", "| " + " | ".join(header) + " |",
                     "|" + "|".join("---" for _ in header) + "|"]
            lines += ["| " + " | ".join(_md_cell(str(c)) for c in r) + " |" for r in rows]
        else:
            widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
            fmt = "  ".join(f"{{:<{w}}}" for w in widths)
            lines = [f"preset {pre.name}", fmt.format(*header), fmt.format(*("-" * w for w in widths))]
            lines += [fmt.format(*r).rstrip() for r in rows]
        blocks.append("\n".join(lines))
    print("\n\n".join(blocks))
    return 0


# --------------------------------------------------------------------------- evaluate

def _evaluate_args(p: argparse.ArgumentParser) -> None:
    from .system import SCENES

    p.add_argument("--controller", metavar="NAME[,NAME...]",
                   help="controllers to evaluate, comma-separated, or 'all' (see --list)")
    p.add_argument("--list", action="store_true", help="list the available controllers and exit")
    p.add_argument("--policy", type=Path, metavar="PATH",
                   help="stable-baselines3 model .zip or run folder (with VecNormalize stats) for --controller ppo")
    p.add_argument("--episodes", type=positive_int, default=20, metavar="N",
                   help="episodes per controller (default: %(default)s)")
    p.add_argument("--seed", type=nonnegative_int, default=0, metavar="S",
                   help="episode j is the env reset with seed S + j, the same for every controller (default: %(default)s)")
    p.add_argument("--randomize", action="store_true", help="domain randomization of the env (per episode)")
    p.add_argument("--preset", default="default", metavar="NAME|FILE.yaml",
                   help="env preset: built-in name or YAML file (default: %(default)s)")
    p.add_argument("--scene", default="full", choices=sorted(SCENES), help="model fidelity (default: %(default)s)")
    p.add_argument("--n-cycles", type=positive_int, metavar="N", help="cycles per episode (default: the env's, 3)")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the summaries as JSON, keyed by controller name")
    p.add_argument("--plots", type=Path, metavar="DIR",
                   help="write first-episode trace plots (PNG) and CSVs of every controller into DIR")
    p.add_argument("--tune", action="store_true",
                   help="re-run the parameter search of the on/off, PWM and thermostat baselines on these episodes "
                        "and print the tuned settings (instead of evaluating)")
    p.add_argument("--batch", type=positive_int, default=64, metavar="N",
                   help="episodes simulated together in one vector env (default: %(default)s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (default: shown on a terminal)")
    g = p.add_argument_group("Ray (docs/scaling.md)")
    g.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS",
                   help="run the episodes as Ray tasks: without ADDRESS on an embedded local Ray sized to the "
                        "machine, with 'auto' or ray://HOST:PORT on that cluster; the JSON is identical to the serial "
                        "run's")
    g.add_argument("--episodes-per-task", type=positive_int, metavar="N",
                   help="episodes per Ray task (default: 1 for optimal, about 2 tasks per CPU for the baselines; "
                        "a ppo policy always runs the serial run's --batch episodes per task)")
    g.add_argument("--checkpoint", type=Path, metavar="FILE.json",
                   help="with --ray: save every finished episode to FILE as it arrives and resume from it "
                        "(default with --json: JSON's name with .episodes.json; removed after success)")


def _progress(total: int, desc: str, off: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="ep", leave=False, disable=True if off else None, file=sys.stderr)


@command("evaluate", "evaluate controllers on the grip-cycle task: cycle time, latencies, temperature, energy, "
                     "force, success", _evaluate_args)
def cmd_evaluate(args: argparse.Namespace) -> int:
    from .controllers import CONTROLLERS, controller_names, make_controller

    if args.list:
        width = max(len(n) for n in CONTROLLERS)
        for name, spec in CONTROLLERS.items():
            print(f"{name:<{width}}  {spec.description}")
        return 0
    _load_preset(args.preset)  # fail on a bad preset before a long run
    from . import evaluation as ev

    env_kwargs = ev.env_kwargs_for(args.preset, args.randomize, args.n_cycles, scene=args.scene)
    Outputs.check_file(args.json, "--json")   # before any work
    Outputs.check_dir(args.plots, "--plots")
    checkpoint = _ray_checkpoint(args)
    if args.tune:
        return _evaluate_tune(args, env_kwargs)
    if not args.controller:
        raise CLIError("give --controller NAME[,NAME...] or 'all' (see --list)")
    names = [n.strip() for n in args.controller.split(",") if n.strip()]
    if names == ["all"]:
        names = controller_names(with_policy=args.policy is not None)
    if not names:
        raise CLIError("--controller: no controller named")
    for n in names:
        if n not in CONTROLLERS:
            raise CLIError(f"unknown controller {n!r} (known: {', '.join(CONTROLLERS)}; or 'all')")
    if len(set(names)) != len(names):
        raise CLIError("--controller: a controller is named twice")
    if args.policy is not None and "ppo" not in names:
        raise CLIError("--policy is only used by --controller ppo")
    if args.policy is not None and not args.policy.exists():
        raise CLIError(f"--policy {str(args.policy)!r} does not exist")
    controllers = {n: make_controller(n, policy=args.policy) for n in names}  # load policies before running
    env_of = {n: env_kwargs for n in names}
    if "ppo" in controllers:
        env_of["ppo"] = {**env_kwargs, **controllers["ppo"].interface_kwargs()}   # its decision interval, inputs
        for diff in controllers["ppo"].env_mismatch(env_of["ppo"]):
            print(f"{PROG}: warning: the policy was trained on another task ({diff})", file=sys.stderr)

    runs = []
    if args.ray is not None:
        runs = _evaluate_ray(args, controllers, env_of, checkpoint)
    else:
        for n, ctrl in controllers.items():
            bar = _progress(args.episodes, n, args.no_progress)
            try:
                run = ev.run_episodes(ctrl, episodes=args.episodes, seed=args.seed, env_kwargs=env_of[n],
                                      batch=args.batch, progress=bar, name=n)
            finally:
                bar.close()
            runs.append(run)
    summaries = {run.name: ev.summarize(run) for run in runs}
    rz = "randomized" if args.randomize else "not randomized"
    print(f"preset {args.preset}, {args.episodes} episodes (seeds {args.seed}..{args.seed + args.episodes - 1}, "
          f"{rz}), {runs[0].task.config.n_cycles} cycles each, T_max {runs[0].task.T_max_K - 273.15:g} °C; "
          f"means over completed cycles")
    print(ev.format_table(summaries))
    if "optimal" in summaries and "cycle_time_bound_s_mean" in summaries["optimal"]:
        print(f"optimal: cycle-time lower bound {summaries['optimal']['cycle_time_bound_s_mean']:.3f} s "
              "(mean over the planned cycles)")
    done = []
    with Outputs() as out:  # every file or none
        if args.json is not None:
            ev.write_json(summaries, out.path(args.json))
            done.append(f"wrote {args.json}")
        if args.plots is not None:
            stage = out.staging_dir(args.plots)
            written = ev.plot_traces(runs, stage)
            for run in runs:
                ev.write_trace_csv(run.trace, stage / f"trace_{run.name}.csv")
            done.append(f"wrote {len(written)} plots and {len(runs)} trace CSVs to {args.plots}/ "
                        f"({', '.join(p.name for p in written)})")
    for line in done:
        print(line)
    if checkpoint is not None:
        checkpoint.unlink(missing_ok=True)   # the outputs are written: nothing left to resume
    return 0


def _ray_checkpoint(args: argparse.Namespace) -> Path | None:
    """The --ray checkpoint file (checked before any work), or None."""
    if args.ray is None:
        for flag, v in (("--episodes-per-task", args.episodes_per_task), ("--checkpoint", args.checkpoint)):
            if v is not None:
                raise CLIError(f"{flag} needs --ray")
        return None
    from .distributed import check_address, require_ray

    check_address(args.ray)
    require_ray()
    if args.tune:
        raise CLIError("--ray does not run --tune")
    path = args.checkpoint
    if path is None and args.json is not None:
        path = args.json.with_name(args.json.stem + ".episodes.json")
    Outputs.check_file(path, "--checkpoint")
    return path


def _evaluate_ray(args: argparse.Namespace, controllers: dict, env_of: dict, checkpoint: Path | None) -> list:
    from .distributed import evaluate

    if checkpoint is not None:
        state = "resuming from" if checkpoint.exists() else "saving finished episodes to"
        print(f"{PROG}: {state} {checkpoint} (run the same command again to resume)", file=sys.stderr)
    bar = _progress(args.episodes * len(controllers), "ray", args.no_progress)
    try:
        runs = evaluate(controllers, episodes=args.episodes, seed=args.seed, env_kwargs_of=env_of, batch=args.batch,
                        episodes_per_task=args.episodes_per_task, progress=bar, checkpoint=checkpoint,
                        address=None if args.ray == "local" else args.ray)
    finally:
        bar.close()
    return list(runs.values())


def _evaluate_tune(args: argparse.Namespace, env_kwargs: dict) -> int:
    from . import evaluation as ev
    from .controllers.tuning import KINDS, tune

    results = {}
    for kind in KINDS:
        res = tune(kind, episodes=args.episodes, seed=args.seed, env_kwargs=env_kwargs,
                   progress_factory=lambda total, desc: _progress(total, desc, args.no_progress))
        results[kind] = res
        best = res["best"]
        if best is None:
            print(f"{kind}: no setting of the {res['evaluated']} tried completed every episode without overheating")
            continue
        print(f"{kind}: {best['settings']}  (cycle {best['cycle_time_s_mean']:.3f} s, peak "
              f"{best['peak_temperature_C_max']:.1f} °C, {res['evaluated']} settings tried)")
    if args.json is not None:
        with Outputs() as out:
            ev.write_json({k: {"best": r["best"], "evaluated": r["evaluated"]} for k, r in results.items()},
                          out.path(args.json))
        print(f"wrote {args.json}")
    return 0


# --------------------------------------------------------------------------- validate

def _validate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="default", help="preset name or YAML override file (default: %(default)s)")
    p.add_argument("--scene", default="full", help="scene (default: %(default)s)")
    p.add_argument("--dt", type=positive_float, default=0.01, metavar="S", help="control step [s] (default: %(default)s)")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE",
                   help="write the comparison plot (finger at A and B against the thesis's tips; coil stretch with "
                        "the thesis's A, B, C) to FILE (.png, .pdf or .svg)")
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the measured quantities and rows")
    p.add_argument("--strict", action="store_true", help="exit 1 if a quantity is outside its band")


@command("validate", "run the chapter 5 integration test (1.7 A x 3 s from delta0 = 90 mm) and compare with "
         "Table 5.3 / section 5.3", _validate_args)
def cmd_validate(args: argparse.Namespace) -> int:
    from . import calibration as cal
    from .system import get_scene

    preset = _load_preset(args.preset)
    get_scene(args.scene)
    Outputs.check_file(args.plot, "--plot")   # before any work
    Outputs.check_file(args.json, "--json")
    fmt = _plot_format(args.plot) if args.plot is not None else None
    traj = cal.simulate_experiment(preset, args.scene, args.dt)
    measured = cal.measure(traj)
    rows = cal.comparison_rows(measured)
    width = max(len(r["quantity"]) for r in rows)
    print(f"chapter 5 integration test, preset {preset.name}, scene {args.scene}, dt {args.dt:g} s")
    print(f"{'quantity':<{width}}  {'thesis':>9}  {'ours':>9}  {'error':>11}  {'band':>10}  within")
    for r in rows:
        mark = "" if r["within"] is None else ("yes" if r["within"] else "NO")
        print(f"{r['quantity']:<{width}}  {r['thesis']:>9.4g}  {r['ours']:>9.4g}  {r['error']:>11}  {r['band']:>10}  "
              f"{mark}")
    missed = [r["quantity"] for r in rows if r["within"] is False]
    print("all quantities within their bands" if not missed else f"outside the band: {', '.join(missed)}")
    with Outputs() as out:  # every file or none
        if args.json is not None:
            out.write_text(args.json, json.dumps({"preset": preset.name, "scene": args.scene, "dt_s": args.dt,
                                                  "measured": measured, "rows": rows}, indent=1, default=float))
        if args.plot is not None:
            cal.plot_experiment(traj, measured, preset, out.path(args.plot), fmt=fmt)
    for path in (args.json, args.plot):
        if path is not None:
            print(f"wrote {path}")
    return 1 if (args.strict and missed) else 0


# --------------------------------------------------------------------------- bench
BENCHES = ("speed", "accuracy", "stability")


def _bench_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("which", choices=BENCHES, help="speed (env steps/s vs CartPole), accuracy (error vs cost "
                   "against the reference), stability (stress tests)")
    p.add_argument("rest", nargs=argparse.REMAINDER, help="arguments of that benchmark (see its --help)")


@command("bench", "benchmarks: speed, accuracy (work-precision), stability", _bench_args)
def cmd_bench(args: argparse.Namespace) -> int:
    import importlib

    module = importlib.import_module(f"sma_grip_env.bench.{args.which}")
    try:
        return int(module.main(args.rest) or 0)
    except SystemExit as exc:  # the benchmark's own parser: --help, or a one-line usage error
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_USAGE)


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("sma-grip-env")
    except Exception:  # noqa: BLE001 - not installed: no version to show
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Simulator and design tools for the SMA-coil actuated compliant finger "
                                            "(Tangestanian 2022).")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for cmd in COMMANDS.values():
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        cmd.add_arguments(p)
        p.set_defaults(_run=cmd.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sma-grip`` with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    from .params import ParameterError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_USAGE)
    try:
        return int(args._run(args) or 0)
    except (CLIError, ParameterError, ValueError) as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        return _broken_pipe()
    except OutputError as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # a file that cannot be read or written (outputs are rolled back)
        where = f": {str(exc.filename)!r}" if exc.filename else ""
        print(f"{PROG}: error: {_one_line(exc.strerror or exc)}{where}", file=sys.stderr)
        return EXIT_USAGE
    except (ArithmeticError, RuntimeError) as exc:  # the simulation failed (non-finite state, no convergence)
        print(f"{PROG}: error: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - a bug: still one line (SMA_GRIP_TRACEBACK=1 shows the traceback)
        if os.environ.get("SMA_GRIP_TRACEBACK"):
            raise
        print(f"{PROG}: error: internal error {type(exc).__name__}: {_one_line(exc)} "
              "(SMA_GRIP_TRACEBACK=1 for the traceback)", file=sys.stderr)
        return EXIT_USAGE


def _broken_pipe() -> int:
    """e.g. `sma-grip presets | head`: stop quietly."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes stdout at exit
    except (OSError, ValueError):  # stdout replaced by an object without a descriptor
        pass
    return 141  # 128 + SIGPIPE, as a shell reports a process killed by it


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
