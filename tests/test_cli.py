"""The ``sma-grip`` command-line tool: in-process via ``main(argv)`` and as a subprocess."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from sma_grip_env.cli import COMMANDS, main
from sma_grip_env.simulate import COLUMNS
from sma_grip_env.params import PRESETS

HEADER = ("time_s,current_A,temperature_C,austenite_fraction,theta1_deg,theta2_deg,theta3_deg,"
          "tendon_force_N,tendon_excursion_mm,tip_x_mm,tip_y_mm")

# thesis Table 2.1, design 2 (15 N): F, H, w, H_r, offset 0, design angles of docs/model.md §4.1
DESIGN_2 = ["design", "--force", "15", "--height", "10", "--width", "15", "--hole-height", "9", "--offset", "0",
            "--angles", "86.66,106.68,76.66"]
# thesis eq. 3.15-3.16 worked example (section 3.1.3)
COIL = ["coil-design", "--force-austenite", "7.5", "--force-martensite", "2.5", "--stroke", "37",
        "--wire-diameter", "0.381", "--coil-diameter", "1.961", "--pitch", "0.1"]


def sim_args(out: Path, *extra: str, duration: str = "1", dt: str = "0.01") -> list[str]:
    return ["simulate", "--preset", "thesis", "--duration", duration, "--dt", dt, "--out", str(out), *extra]


def read_csv(path: Path) -> tuple[str, list[dict[str, str]]]:
    text = path.read_text()
    return text.splitlines()[0], list(csv.DictReader(text.splitlines()))


def assert_user_error(code: int, err: str) -> None:
    assert code == 2
    lines = err.strip("\n").splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sma-grip: error: "), err
    assert "Traceback" not in err


# --------------------------------------------------------------------------- structure

def test_registry_has_the_subcommands():
    assert {"simulate", "design", "coil-design", "presets"} <= set(COMMANDS)


def test_help_exits_zero(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in ("simulate", "design", "coil-design", "presets"):
        assert name in out


def test_no_subcommand_is_a_usage_error(capsys):
    assert_user_error(main([]), capsys.readouterr().err)


# --------------------------------------------------------------------------- simulate

def test_simulate_pulse_writes_csv_and_summary(tmp_path, capsys):
    out = tmp_path / "sub" / "run.csv"  # into an existing directory (a missing one is an error, issue 18)
    out.parent.mkdir()
    assert main(sim_args(out, "--current", "2", "--on-time", "0.5")) == 0
    header, rows = read_csv(out)
    assert header == HEADER == ",".join(COLUMNS)
    assert len(rows) == 101  # duration/dt + 1, from t = 0 inclusive
    assert float(rows[0]["time_s"]) == 0.0 and float(rows[-1]["time_s"]) == pytest.approx(1.0)
    assert float(rows[0]["current_A"]) == 2.0 and float(rows[-1]["current_A"]) == 0.0
    assert float(rows[0]["temperature_C"]) == pytest.approx(20.0)
    assert max(float(r["temperature_C"]) for r in rows) > 30.0
    summary = capsys.readouterr().out.strip().splitlines()
    assert len(summary) == 1
    assert "101 rows" in summary[0] and str(out) in summary[0]
    assert "tendon force" in summary[0] and "peak temperature" in summary[0]


def test_simulate_row_count_with_other_dt(tmp_path):
    out = tmp_path / "run.csv"
    assert main(sim_args(out, "--current", "1", "--on-time", "0.2", duration="0.5", dt="0.05") + ["--scene", "fast"]) == 0
    assert len(read_csv(out)[1]) == 11


def test_simulate_profile(tmp_path):
    prof = tmp_path / "profile.csv"
    prof.write_text("time_s,current_A\n0,0\n0.2,2.5\n0.6,0\n")
    out = tmp_path / "run.csv"
    assert main(sim_args(out, "--profile", str(prof))) == 0
    _, rows = read_csv(out)
    assert len(rows) == 101
    current = {round(float(r["time_s"]), 6): float(r["current_A"]) for r in rows}
    assert current[0.0] == 0.0 and current[0.1] == 0.0
    assert current[0.2] == 2.5 and current[0.5] == 2.5
    assert current[0.6] == 0.0 and current[1.0] == 0.0


@pytest.mark.slow
def test_simulate_reference_short(tmp_path):
    out = tmp_path / "ref.csv"
    assert main(sim_args(out, "--current", "2", "--on-time", "0.1", "--reference", duration="0.2")) == 0
    header, rows = read_csv(out)
    assert header == HEADER and len(rows) == 21


@pytest.mark.slow
def test_simulate_plot_writes_png(tmp_path, capsys):
    out, png = tmp_path / "run.csv", tmp_path / "plots" / "run.png"
    png.parent.mkdir()
    assert main(sim_args(out, "--current", "2", "--on-time", "0.5", "--plot", str(png))) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 10_000
    assert str(png) in capsys.readouterr().out


def test_simulate_default_preset_and_yaml_override(tmp_path):
    assert main(["simulate", "--preset", "default", "--current", "1.7", "--on-time", "0.5", "--duration", "0.5",
                 "--dt", "0.05", "--out", str(tmp_path / "d.csv")]) == 0
    cfg = tmp_path / "hot.yaml"
    cfg.write_text("base: thesis\nthermal:\n  h_W_m2K: 90.0\n")
    assert main(["simulate", "--preset", str(cfg), "--current", "2", "--on-time", "0.5", "--duration", "0.5",
                 "--dt", "0.05", "--out", str(tmp_path / "y.csv")]) == 0
    assert len(read_csv(tmp_path / "y.csv")[1]) == 11


def test_simulate_defaults_to_the_default_preset_like_evaluate(tmp_path, capsys):
    """Issue 18: simulate and evaluate default to the same preset; --help names every preset."""
    assert main(["simulate", "--current", "1.7", "--on-time", "0.2", "--duration", "0.2", "--dt", "0.05",
                 "--out", str(tmp_path / "d.csv")]) == 0
    assert "(preset default," in capsys.readouterr().out
    assert main(["simulate", "--help"]) == 0
    helptext = " ".join(capsys.readouterr().out.split())
    assert f"built-in preset ({', '.join(PRESETS)})" in helptext and "uncalibrated" in helptext


@pytest.mark.parametrize("flag", ["--out", "--plot"])
def test_simulate_into_a_missing_directory_fails_before_any_work(tmp_path, capsys, flag):
    missing = tmp_path / "absent" / "dir"
    argv = sim_args(tmp_path / "r.csv", "--current", "1", "--on-time", "0.5")
    argv += [flag, str(missing / ("r.csv" if flag == "--out" else "r.png"))]
    assert_user_error(main(argv), err := capsys.readouterr().err)
    assert "does not exist" in err and flag in err
    assert not (tmp_path / "absent").exists() and not (tmp_path / "r.csv").exists()


def test_evaluate_json_into_a_missing_directory_fails_before_any_work(tmp_path, capsys):
    argv = ["evaluate", "--controller", "onoff", "--episodes", "1", "--json", str(tmp_path / "absent" / "r.json")]
    assert_user_error(main(argv), capsys.readouterr().err)
    assert not (tmp_path / "absent").exists()


def test_policy_relative_path_is_found_from_another_working_directory(tmp_path, monkeypatch):
    """`--policy runs/ppo-default` from a working directory elsewhere (a Ray Tune trial's
    folder): found in the repository; a path that exists nowhere is still one clear error."""
    from sma_grip_env.controllers.ppo import PolicyNotFound, find_policy_files

    monkeypatch.chdir(tmp_path)
    model, stats = find_policy_files("runs/ppo-default")
    assert model.name == "best_model.zip" and model.is_file() and stats.name == "best_vecnormalize.pkl"
    with pytest.raises(PolicyNotFound, match="does not exist"):
        find_policy_files("runs/no-such-run")


# --------------------------------------------------------------------------- design tools

def test_design_json_reproduces_table_2_1_design_2(capsys):
    assert main([*DESIGN_2, "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out)  # stdout holds the JSON object and nothing else
    assert set(data) == {"t_mm", "Lf_mm"}
    assert data["t_mm"] == pytest.approx([2.1208] * 3, abs=1e-3)
    assert data["Lf_mm"] == pytest.approx([11.918, 14.670, 10.542], abs=1e-3)


def test_design_table(capsys):
    assert main(DESIGN_2) == 0
    out = capsys.readouterr().out
    assert "t_mm" in out and "Lf_mm" in out and "2.1208" in out and "14.6705" in out


def test_coil_design_reproduces_eq_3_15_3_16(capsys):
    assert main([*COIL, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"alpha_Af_deg", "alpha_Mf_deg", "n_loops", "n_loops_rounded", "trained_length_mm"}
    assert data["alpha_Af_deg"] == pytest.approx(10.6, abs=0.15)
    assert data["alpha_Mf_deg"] == pytest.approx(21.0, abs=0.15)
    assert data["n_loops_rounded"] == 34 and round(data["n_loops"]) == 34
    assert 13.0 < data["trained_length_mm"] < 13.6


def test_coil_design_table(capsys):
    assert main(COIL) == 0
    out = capsys.readouterr().out
    assert "alpha_Af" in out and "-> 34" in out


# --------------------------------------------------------------------------- presets

def test_presets_table(capsys):
    assert main(["presets", "--preset", "thesis"]) == 0
    out = capsys.readouterr().out
    for word in ("key", "value", "description", "source", "status", "finger.L0_m", "kinetics.As_K", "Table 2.2"):
        assert word in out


def test_presets_markdown_all(capsys):
    assert main(["presets", "--markdown"]) == 0
    out = capsys.readouterr().out
    assert "| key | value | description | source | status |" in out
    assert "`thesis`" in out and "`default`" in out
    rows = [ln for ln in out.splitlines() if ln.startswith("| thermal.R_ohm |")]
    assert len(rows) == len(PRESETS) and all(ln.count(" | ") == 4 for ln in rows)


# --------------------------------------------------------------------------- user mistakes

@pytest.fixture
def bad_files(tmp_path):
    files = {
        "missing_cols.csv": "t,i\n0,1\n",
        "non_numeric.csv": "time_s,current_A\n0,abc\n",
        "decreasing.csv": "time_s,current_A\n0,1\n0.5,1\n0.2,0\n",
        "late_start.csv": "time_s,current_A\n0.1,1\n",
        "negative.csv": "time_s,current_A\n0,-1\n",
        "nan.csv": "time_s,current_A\n0,nan\n",
        "empty.csv": "",
        "unknown_key.yaml": "base: thesis\nthermal:\n  h_W_m2K_typo: 90\n",
        "bad_value.yaml": "base: thesis\nthermal:\n  h_W_m2K: -5\n",
        "bad_base.yaml": "base: nope\n",
        "bad_syntax.yaml": "base: thesis\nthermal: [1, 2\n  x: :\n",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "binary.csv").write_bytes(b"\xff\xfe\x00\x00\x81garbage")
    return tmp_path


PULSE = ["--current", "2", "--on-time", "0.5"]
SIM_MISTAKES = {
    "dt zero": (PULSE, {"dt": "0"}),
    "dt negative": (PULSE, {"dt": "-0.01"}),
    "dt nan": (PULSE, {"dt": "nan"}),
    "negative duration": (PULSE, {"duration": "-1"}),
    "duration inf": (PULSE, {"duration": "inf"}),
    "current nan": (["--current", "nan", "--on-time", "0.5"], {}),
    "current inf": (["--current", "inf", "--on-time", "0.5"], {}),
    "on-time nan": (["--current", "1", "--on-time", "NaN"], {}),
    "negative current": (["--current", "-1", "--on-time", "0.5"], {}),
    "current not a number": (["--current", "two", "--on-time", "0.5"], {}),
    "unknown preset": ([*PULSE, "--preset", "nope"], {}),
    "missing preset file": ([*PULSE, "--preset", "{tmp}/absent.yaml"], {}),
    "unknown yaml key": ([*PULSE, "--preset", "{tmp}/unknown_key.yaml"], {}),
    "non-physical yaml value": ([*PULSE, "--preset", "{tmp}/bad_value.yaml"], {}),
    "unknown yaml base": ([*PULSE, "--preset", "{tmp}/bad_base.yaml"], {}),
    "malformed yaml": ([*PULSE, "--preset", "{tmp}/bad_syntax.yaml"], {}),
    "unknown scene": ([*PULSE, "--scene", "nope"], {}),
    "missing profile": (["--profile", "{tmp}/absent.csv"], {}),
    "profile is a directory": (["--profile", "{tmp}"], {}),
    "profile missing columns": (["--profile", "{tmp}/missing_cols.csv"], {}),
    "profile non-numeric": (["--profile", "{tmp}/non_numeric.csv"], {}),
    "profile decreasing time": (["--profile", "{tmp}/decreasing.csv"], {}),
    "profile not from 0": (["--profile", "{tmp}/late_start.csv"], {}),
    "profile negative current": (["--profile", "{tmp}/negative.csv"], {}),
    "profile nan": (["--profile", "{tmp}/nan.csv"], {}),
    "profile empty": (["--profile", "{tmp}/empty.csv"], {}),
    "profile binary": (["--profile", "{tmp}/binary.csv"], {}),
    "profile and pulse": (["--profile", "{tmp}/nan.csv", *PULSE], {}),
    "neither profile nor pulse": ([], {}),
    "current without on-time": (["--current", "1"], {}),
    "plot unsupported type": ([*PULSE, "--plot", "{tmp}/run.jpg"], {}),
    "plot is a directory": ([*PULSE, "--plot", "{tmp}"], {}),
}


@pytest.mark.parametrize("name", list(SIM_MISTAKES))
def test_simulate_user_mistakes_exit_2_one_line(name, bad_files, capsys):
    extra, kw = SIM_MISTAKES[name]
    out = bad_files / "out.csv"
    argv = sim_args(out, *(a.format(tmp=bad_files) for a in extra), **kw)
    assert_user_error(main(argv), capsys.readouterr().err)
    assert not out.exists()


DESIGN_BASE = ["design", "--force", "15", "--height", "10", "--width", "15", "--hole-height", "9"]
OTHER_MISTAKES = {
    "angles two values": [*DESIGN_BASE, "--angles", "86.66,106.68"],
    "angles four values": [*DESIGN_BASE, "--angles", "1,2,3,4"],
    "angles not numbers": [*DESIGN_BASE, "--angles", "a,b,c"],
    "angles empty item": [*DESIGN_BASE, "--angles", "1,,3"],
    "angles nan": [*DESIGN_BASE, "--angles", "nan,100,80"],
    "angles zero": [*DESIGN_BASE, "--angles", "0,100,80"],
    "angles missing": DESIGN_BASE,
    "design force nan": [*DESIGN_2, "--force", "nan"],
    "design negative width": [*DESIGN_2, "--width", "-15"],
    "design infeasible force (library ValueError)": [*DESIGN_2, "--force", "1e5"],
    "coil F_M above F_A (library ValueError)": [*COIL, "--force-martensite", "9"],
    "coil D not above d (library ValueError)": [*COIL, "--coil-diameter", "0.3"],
    "coil stroke inf": [*COIL, "--stroke", "inf"],
    "presets unknown preset": ["presets", "--preset", "nope"],
    "unknown subcommand": ["fly"],
}


@pytest.mark.parametrize("name", list(OTHER_MISTAKES))
def test_other_user_mistakes_exit_2_one_line(name, capsys):
    code = main(OTHER_MISTAKES[name])
    captured = capsys.readouterr()
    assert_user_error(code, captured.err)
    assert captured.out == ""


def test_error_message_names_the_problem(tmp_path, capsys):
    cases = {
        "dt": sim_args(tmp_path / "o.csv", *PULSE, dt="0"),
        "nope": [*sim_args(tmp_path / "o.csv", *PULSE), "--preset", "nope"],
        "--angles": [*DESIGN_BASE, "--angles", "1,2"],
    }
    for needle, argv in cases.items():
        assert main(argv) == 2
        assert needle in capsys.readouterr().err
    cfg = tmp_path / "typo.yaml"
    cfg.write_text("base: thesis\nthermal:\n  h_W_m2K_typo: 90\n")
    assert main([*sim_args(tmp_path / "o.csv", *PULSE), "--preset", str(cfg)]) == 2
    assert "h_W_m2K_typo" in capsys.readouterr().err


# --------------------------------------------------------------------------- subprocess

def _console_script() -> Path:
    return Path(sys.executable).with_name("sma-grip")


def run(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("launcher", ["console-script", "module"])
@pytest.mark.slow
def test_subprocess_user_error_has_no_traceback(launcher, tmp_path):
    if launcher == "console-script":
        exe = _console_script()
        if not exe.exists():
            pytest.skip("console script not installed (pip install -e .)")
        prefix = [str(exe)]
    else:
        prefix = [sys.executable, "-m", "sma_grip_env"]
    cfg = tmp_path / "typo.yaml"
    cfg.write_text("base: default\nkinetics:\n  Ms_Kelvin: 340\n")
    proc = run([*prefix, "simulate", "--preset", str(cfg), "--current", "1", "--on-time", "1", "--duration", "1",
                "--dt", "0.01", "--out", str(tmp_path / "o.csv")])
    assert_user_error(proc.returncode, proc.stderr)
    assert "Ms_Kelvin" in proc.stderr
    proc = run([*prefix, "simulate", "--dt", "nan", "--current", "1", "--on-time", "1", "--duration", "1",
                "--out", str(tmp_path / "o.csv")])
    assert_user_error(proc.returncode, proc.stderr)


@pytest.mark.slow
def test_subprocess_module_json_stdout_is_pure():
    proc = run([sys.executable, "-m", "sma_grip_env", *DESIGN_2, "--json"])
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["Lf_mm"] == pytest.approx([11.918, 14.670, 10.542], abs=1e-3)
    assert proc.stdout.count("\n") == 1
