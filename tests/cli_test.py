"""The command line end to end, in temporary directories, on short horizons."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from mfsmc.cli import main
from mfsmc.cli.main import cli
from mfsmc.scenarios import THESIS_CASES


def invoke(*args: str) -> tuple[int, str, str]:
    """Run the console entry point in-process: (exit code, stdout, stderr)."""
    runner = CliRunner()
    result = runner.invoke(cli, list(args), catch_exceptions=False, standalone_mode=True)
    return result.exit_code, result.stdout, result.stderr


def run_mfsmc(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """The real console script in a subprocess (what a user types)."""
    return subprocess.run([sys.executable, "-m", "mfsmc", *args], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": ""})  # fmt: skip


SCENARIO = """
[plant]
builtin = "mck-linear"
params = {m = 2.0, c = 0.8, k = 2.0}

[reference]
kind = "sine"
amplitude = 1.0

[controller]
law = "model_free"
lam = 20.0
eta = 0.1
switching = "boundary_layer"

[simulation]
t_final = 2.0
ts = 1e-4
settle = 0.5
"""


@pytest.fixture(scope="module")
def short_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rep") / "report"
    code = main_exit("reproduce", "--out", str(out), "--t-final", "2", "--jobs", "2")
    assert code == 0
    return out


def main_exit(*args: str) -> int:
    try:
        main(list(args))
    except SystemExit as exit_:
        return int(exit_.code or 0)
    return 0


def test_reproduce_writes_the_report(short_report: Path) -> None:
    summary = json.loads((short_report / "summary.json").read_text())
    assert list(summary["cases"]) == list(THESIS_CASES)
    for case in summary["cases"].values():
        assert {"metrics", "published", "ratio"} <= set(case)
        assert set(case["ratio"]) == set(case["published"])
        assert all(r is None or r > 0 for r in case["ratio"].values())
    assert set(summary["claims"]) == {
        "sign-law-tracks-and-chatters", "boundary-layer-smooth", "sliding-condition-holds",
        "same-law-every-plant", "model-free-beats-model-based",
    }  # fmt: skip
    for claim in summary["claims"].values():
        assert claim["holds"] in (True, False) and claim["evidence"]
    assert any("moving" in d for d in summary["departures"])


def test_reproduce_draws_the_figure_set_small(short_report: Path) -> None:
    for case_id in THESIS_CASES:
        pngs = sorted((short_report / "figures" / case_id).glob("*.png"))
        second_order = not case_id.startswith(("mf-lin1", "mf-non1"))
        assert len(pngs) == (10 if second_order else 8), case_id
        assert all(p.stat().st_size < 300_000 for p in pngs)
        assert (short_report / "figures" / case_id / ("boundary_layer.png" if case_id.endswith("-bl") else "sliding_condition.png")).exists()


def test_reproduce_reports_are_readable(short_report: Path) -> None:
    md = (short_report / "report.md").read_text()
    assert "| mf-lin2-sign | eq. 60 | position |" in md
    assert "## Claims" in md and "departs from the thesis" in md
    html = (short_report / "report.html").read_text()
    per_case = sum(10 if not c.startswith(("mf-lin1", "mf-non1")) else 8 for c in THESIS_CASES)
    assert html.count("data:image/png;base64,") == per_case + 3  # and one figure for each of three claims
    assert "src=\"figures/" not in html  # self-contained


def test_reproduce_subset_without_figures(tmp_path: Path) -> None:
    out = tmp_path / "r"
    code = main_exit("reproduce", "--out", str(out), "--cases", "mf-lin1-sign,mf-lin1-bl", "mf-non1-bl",
                     "--t-final", "1.5", "--no-figures", "--jobs", "1")  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["cases"]) == ["mf-lin1-sign", "mf-lin1-bl", "mf-non1-bl"]
    assert not (out / "figures").exists()
    assert summary["claims"]["model-free-beats-model-based"]["holds"] is None


def test_reproduce_replaces_an_old_report_only_on_success(tmp_path: Path) -> None:
    out = tmp_path / "r"
    args = ("reproduce", "--out", str(out), "--t-final", "1", "--jobs", "1")
    assert main_exit(*args, "--cases", "mf-lin1-sign") == 0
    old = (out / "summary.json").read_text()
    assert (out / "figures" / "mf-lin1-sign").is_dir()
    assert main_exit("reproduce", "--out", str(out), "--cases", "nope") == 2
    assert (out / "summary.json").read_text() == old  # untouched by a failed run
    assert main_exit(*args, "--cases", "mf-lin1-bl", "--no-figures") == 0
    assert json.loads((out / "summary.json").read_text())["cases"].keys() == {"mf-lin1-bl"}
    assert not (out / "figures").exists()  # the old report's figures were mfsmc's: replaced, none stale
    assert sorted(p.name for p in out.iterdir()) == [".mfsmc-manifest.json", "method.md", "report.html", "report.md",
                                                   "summary.json"]
    assert [p.name for p in tmp_path.iterdir()] == ["r"]  # no temporary directory left behind


def test_run_prints_one_json_object(tmp_path: Path) -> None:
    path = tmp_path / "case.toml"
    path.write_text(SCENARIO)
    code, out, err = invoke("run", str(path), "--json")
    assert code == 0
    doc = json.loads(out)  # exactly one object: json.loads fails on anything more
    assert doc["scenario"] == "case"
    assert len(doc["metrics"]["max_abs_error"]) == 3 and doc["metrics"]["diverged"] is False


def test_run_writes_the_trajectory_and_figures(tmp_path: Path) -> None:
    path = tmp_path / "case.toml"
    path.write_text(SCENARIO)
    code, out, _ = invoke("run", str(path), "--out", str(tmp_path / "o"), "--plot")
    assert code == 0 and "max_abs_error" in out
    assert {p.name for p in (tmp_path / "o").iterdir()} == {"run.npz", "metrics.json", "figures", ".mfsmc-manifest.json"}
    assert len(list((tmp_path / "o" / "figures").glob("*.png"))) == 10


@pytest.mark.parametrize("formats", [("csv",), ("parquet",), ("npz", "csv", "parquet"), ("none",)])
def test_run_writes_the_formats_asked_for(tmp_path: Path, formats: tuple[str, ...]) -> None:
    path = tmp_path / "case.toml"
    path.write_text(SCENARIO)
    code, _, _ = invoke("run", str(path), "--out", str(tmp_path / "o"), *(a for f in formats for a in ("--format", f)))
    assert code == 0
    expected = {f"run.{f}" for f in formats if f != "none"} | {"metrics.json", ".mfsmc-manifest.json"}
    assert {p.name for p in (tmp_path / "o").iterdir()} == expected
    if "parquet" in formats:
        import pandas as pd

        frame = pd.read_parquet(tmp_path / "o" / "run.parquet")
        assert len(frame) == 20_001 and {"x0", "xd0", "u", "s"} <= set(frame.columns)


def test_plot_without_out_writes_into_a_directory_it_names(tmp_path: Path) -> None:
    (tmp_path / "case.toml").write_text(SCENARIO)
    proc = run_mfsmc("run", "case.toml", "--plot", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "wrote mfsmc-run-case/" in proc.stdout
    assert len(list((tmp_path / "mfsmc-run-case" / "figures").glob("*.png"))) == 10


def test_run_a_user_plant_module(tmp_path: Path) -> None:
    (tmp_path / "my_plants.py").write_text(
        "import math\n\ndef duffing(t, x):\n    return -0.3 * x[1] - x[0] - 2.0 * x[0] ** 3 + 0.5 * math.cos(t)\n"
    )
    (tmp_path / "duffing.toml").write_text(
        SCENARIO.replace('builtin = "mck-linear"\nparams = {m = 2.0, c = 0.8, k = 2.0}',
                         'function = "my_plants:duffing"\norder = 2\ngain = 0.8')  # fmt: skip
    )
    proc = run_mfsmc("run", "duffing.toml", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout)["metrics"]
    assert metrics["diverged"] is False and metrics["max_abs_error"][0] < 1e-4


BAD = [
    ("unknown key", SCENARIO.replace("eta = 0.1", "eta = 0.1\ngamma = 3"), "controller.gamma: unknown key"),
    ("wrong type", SCENARIO.replace("lam = 20.0", 'lam = "fast"'), "controller.lam: input should be a valid number"),
    ("missing field", SCENARIO.replace("ts = 1e-4\n", ""), "simulation.ts: missing (required)"),
    ("out of range", SCENARIO.replace("eta = 0.1", "eta = -0.1"), "controller.eta: input should be greater than 0"),
    ("K below eta", SCENARIO.replace("eta = 0.1", "eta = 0.1\nK = 0.01"), "controller: K must be >= eta"),
    ("bad switching", SCENARIO.replace('"boundary_layer"', '"tanh"'), "controller.switching: input should be 'sign', 'sat', 'boundary_layer' or 'super_twisting'"),
    ("toml syntax", SCENARIO.replace("lam = 20.0", "lam = = 20"), "re:TOML syntax error: .*line 12, column 7"),
    ("no import", SCENARIO.replace('builtin = "mck-linear"', 'function = "no_such_module:f"\norder = 2').replace(
        "params = {m = 2.0, c = 0.8, k = 2.0}\n", ""), "plant.function: no module 'no_such_module' in the scenario file's folder"),
    ("unknown plant", SCENARIO.replace("mck-linear", "mck"), "plant.builtin: must be one of"),
    ("reference kind", SCENARIO.replace('kind = "sine"', 'kind = "square"'),
     "reference.kind: 'square' is not one of sine, polynomial, smooth_step"),  # no validator's own names
    ("tolerance", SCENARIO.replace("settle = 0.5", "settle = 0.5\ntolerance = -1.0"), "simulation.tolerance: "),
    ("x0 length", SCENARIO.replace("settle = 0.5", "settle = 0.5\nx0 = [0.0]"), "simulation.x0: must hold 2 values"),
    ("infinite horizon", SCENARIO.replace("t_final = 2.0", "t_final = inf"), "simulation.t_final: must be a finite number, got inf"),
    ("NaN x0", SCENARIO.replace("settle = 0.5", "settle = 0.5\nx0 = [0.0, nan]"), "simulation.x0[1]: must be a finite number"),
    ("union member", SCENARIO + "[sensor]\nnoise_std = -1.0\n", "sensor.noise_std: input should be greater than or equal to 0"),
    ("sys.exit on import", SCENARIO.replace('builtin = "mck-linear"', 'function = "exits:f"\norder = 2').replace(
        "params = {m = 2.0, c = 0.8, k = 2.0}\n", ""), "plant.function: cannot import module 'exits' (it called sys.exit(3))"),
]


@pytest.mark.parametrize(("name", "text", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_scenarios_get_one_line_and_exit_2(name: str, text: str, message: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    (tmp_path / "exits.py").write_text("import sys\nsys.exit(3)\n")
    out = tmp_path / "out"
    proc = run_mfsmc("run", str(path), "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert lines[0].startswith(f"mfsmc: error: {path}: ")
    if message.startswith("re:"):
        assert re.search(message[3:], lines[0]), lines[0]
    else:
        assert message in lines[0], lines[0]
    assert not out.exists() and {p.name for p in tmp_path.iterdir()} <= {"bad.toml", "exits.py", "__pycache__"}


def test_list_names_cases_and_plants() -> None:
    code, out, _ = invoke("list")
    assert code == 0
    for case_id in THESIS_CASES:
        assert case_id in out
    assert "mck-linear" in out and "m = 2, c = 0.8, k = 2" in out


@pytest.mark.parametrize("command", ["reproduce", "run", "list", "bench", "export-c"])
def test_help_is_complete(command: str) -> None:
    code, out, _ = invoke(command, "--help")
    assert code == 0 and "Usage: " in out and "--help" in out


def test_bench_prints_its_report_as_json_and_as_a_table(monkeypatch: pytest.MonkeyPatch) -> None:
    """The command's two outputs of one report, with its derived ratios computed (the measurement itself is the
    slow test below: it compiles a dozen loops and drifts never seen before, about a minute)."""
    import dataclasses

    import mfsmc.bench

    figures = {f.name: float(i + 2) for i, f in enumerate(dataclasses.fields(mfsmc.bench.BenchReport))}
    figures |= {"steps": 300_000, "repeats": 1, "python_steps": 200, "c_compiler": "gcc -O2", "first_run": None,
                "step_us": {"simple_pid.PID": 0.7, "model_free": 0.5}, "exported_c_step_ns": None}  # fmt: skip
    report = mfsmc.bench.BenchReport(**figures)
    asked = []
    monkeypatch.setattr(mfsmc.bench, "benchmark", lambda **kw: asked.append(kw) or report)
    code, out, _ = invoke("bench", "--repeats", "1", "--python-steps", "200", "--no-first-run", "--json")
    assert code == 0 and asked == [{"repeats": 1, "python_steps": 200, "c": True, "compiler": None, "reproduce": False}]
    printed = json.loads(out)
    assert printed["compiled_ns_per_step"] == figures["compiled_ns_per_step"]
    assert printed["ratio_to_c_reuse"] == pytest.approx(figures["compiled_ns_per_step"] / figures["c_reuse_ns_per_step"])
    assert printed["speedup_over_python"] == pytest.approx(figures["python_ns_per_step"] / figures["compiled_ns_per_step"])
    code, text, _ = invoke("bench", "--repeats", "1", "--no-first-run")
    assert code == 0 and "a new drift of the arm (B a function of x)" in text


@pytest.mark.slow
def test_bench_json_runs(tmp_path: Path) -> None:
    code, out, _ = invoke("bench", "--repeats", "1", "--python-steps", "200", "--no-c", "--no-first-run", "--json")
    assert code == 0
    report = json.loads(out)
    assert report["steps"] == 300_000 and report["compiled_ns_per_step"] > 0 and report["c_fresh_ns_per_step"] is None
    assert report["new_drift_compile_s"] > 0 and report["first_run"] is None
    assert report["first_tier_ns_per_step"] > 0 and report["arm_first_tier_ns_per_step"] > 0
    assert report["parameters_ns_per_step"] > 0 and report["parameters_ratio_to_c_reuse_parameters"] is None
    assert report["new_drift_specialised_compile_s"] > report["new_drift_compile_s"] > 0  # the first tier's point
    assert report["new_arm_drift_compile_s"] > 0 and report["first_tier_ratio_to_c_reuse"] is None
    assert set(report["step_us"]) >= {"simple_pid.PID", "model_free", "tdc", "ipid", "pid"}
    assert report["exported_c_step_ns"] is None  # --no-c: no compiler is used


@pytest.mark.slow  # bench_test's test of both C sweep yardsticks runs in the default suite
def test_bench_sweep_times_the_batched_loop_beside_both_c_builds(tmp_path: Path) -> None:
    proc = run_mfsmc("bench", "--sweep", "16", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    figures = json.loads(proc.stdout)
    assert figures["cells"] == 16 and figures["steps"] == 300_000 and figures["wall_s"] > 0
    assert figures["trajectory_steps_per_s"] == pytest.approx(16 * 300_000 / figures["wall_s"])
    if shutil.which("gcc") or shutil.which("cc"):
        assert "-ffp-contract=off" in figures["c_compiler"] and figures["c_contracted_wall_s"] > 0
        for check in (figures["c_check"], figures["c_contracted_check"]):
            assert check == pytest.approx(figures["check"], rel=1e-6)  # the same loop in C
        text = run_mfsmc("bench", "--sweep", "16", cwd=tmp_path)
        assert text.returncode == 0 and "mfsmc.simulate_batch" in text.stdout
        assert "as mfsmc computes" in text.stdout and "with contraction" in text.stdout


def test_files_that_are_not_scenarios_say_so_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)))
    (tmp_path / "huge.toml").write_text(SCENARIO + "[extra]\nvalues = [" + "1.0, " * 500_000 + "]\n")
    for name, message in (("binary.toml", "is not a text file"), ("huge.toml", "a scenario or sweep file is a few kB"),
                          ("missing.toml", "no such scenario file")):  # fmt: skip
        start = time.perf_counter()
        proc = run_mfsmc("run", name, cwd=tmp_path)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
        assert proc.stderr.startswith(f"mfsmc: error: {name}: ") and message in proc.stderr
        assert time.perf_counter() - start < 20.0


def test_run_takes_a_thesis_case_id(tmp_path: Path) -> None:
    proc = run_mfsmc("run", "mf-lin2-sign", "--t-final", "0.5", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["scenario"] == "mf-lin2-sign"


def test_a_horizon_short_of_t_final_is_said(tmp_path: Path) -> None:
    path = tmp_path / "odd.toml"
    path.write_text(SCENARIO.replace("t_final = 2.0", "t_final = 2.0").replace("ts = 1e-4", "ts = 0.7").replace(
        "settle = 0.5", "settle = 0.0"))  # fmt: skip
    proc = run_mfsmc("run", str(path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "the run ends at t = 1.4 s, the last sample at or before t_final = 2 s" in proc.stderr


def test_out_that_cannot_be_a_directory_is_refused_before_the_run(tmp_path: Path) -> None:
    (tmp_path / "case.toml").write_text(SCENARIO)
    (tmp_path / "afile").write_text("x")
    for out in ("afile", "afile/sub"):
        proc = run_mfsmc("run", "case.toml", "--out", out, cwd=tmp_path)
        assert proc.returncode == 2 and proc.stdout == "" and proc.stderr.count("\n") == 1, proc.stderr
        assert "cannot be a directory" in proc.stderr or "is a file, not a directory" in proc.stderr
    assert (tmp_path / "afile").read_text() == "x"


def test_bench_with_a_compiler_that_is_not_there_says_so(tmp_path: Path) -> None:
    proc = run_mfsmc("bench", "--cc", "/nonexistent/cc", "--repeats", "1", cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr == "mfsmc: error: --cc '/nonexistent/cc': no such C compiler " \
        "(give a name on PATH or the path of an executable)\n"


def test_a_memory_error_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mfsmc.scenarios import loader

    def exhausted(*args: object, **kwargs: object) -> None:
        raise MemoryError

    monkeypatch.setattr(loader.Scenario, "run", exhausted)
    (tmp_path / "case.toml").write_text(SCENARIO)
    code, out, err = invoke("run", str(tmp_path / "case.toml"))
    assert code == 2 and out == "" and err.startswith("mfsmc: error: out of memory") and err.count("\n") == 1


def test_reproducing_one_case_says_which_claims_are_not_decided(tmp_path: Path) -> None:
    proc = run_mfsmc("reproduce", "--cases", "mf-lin1-sign", "--t-final", "1", "--no-figures", "--out", "r", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"claims: \d hold(, \d does? not)?, \d not decided", proc.stdout), proc.stdout


# -- what the command line must not do: empty files, corrupted JSON, modules it cannot find --------------------------------
def test_record_every_zero_with_plot_or_a_trajectory_file_is_refused_and_writes_nothing(tmp_path: Path) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(SCENARIO)
    for extra, words in ((["--plot"], "nothing to plot"), (["--format", "csv"], "a trajectory file would be empty")):
        code, out, err = invoke("run", str(scenario), "--record-every", "0", "--out", str(tmp_path / "o"), *extra)
        assert code == 2 and words in err and err.count("\n") == 1 and not (tmp_path / "o").exists()
    code, out, err = invoke("run", str(scenario), "--record-every", "0", "--out", str(tmp_path / "o"))
    assert code == 0 and "wrote the metrics only" in err
    assert sorted(p.name for p in (tmp_path / "o").iterdir() if not p.name.startswith(".")) == ["metrics.json"]


NOISY_MODULE = '''
print("loading my plant")

def drift(t, x):
    print("in the drift")
    return -2.0 * x[0] - 0.5 * x[1]
'''


def test_json_goes_out_whole_whatever_the_users_module_prints_and_notes_stay_on_stderr(tmp_path: Path) -> None:
    (tmp_path / "noisy.py").write_text(NOISY_MODULE)
    text = SCENARIO.replace('builtin = "mck-linear"', 'function = "noisy:drift"\norder = 2').replace(
        "params = {m = 2.0, c = 0.8, k = 2.0}\n", "")  # fmt: skip
    (tmp_path / "s.toml").write_text(text)
    done = run_mfsmc("run", "s.toml", "--json", "--t-final", "0.10005", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)  # one JSON object, nothing else
    assert doc["metrics"]["samples"] > 0 and doc["failure"] is None
    assert "loading my plant" in done.stderr and "note: the run ends at t = 0.1 s" in done.stderr


def test_a_scenarios_module_is_found_beside_it_from_any_directory_and_a_tuned_file_runs_from_its_own(tmp_path: Path) -> None:
    project = tmp_path / "project"
    project.mkdir()
    (project / "my_plant.py").write_text("def drift(t, x):\n    return -(0.8 * x[1] + 2.0 * x[0]) / 2.0\n")
    text = SCENARIO.replace('builtin = "mck-linear"', 'function = "my_plant:drift"\norder = 2\ngain = 0.5').replace(
        "params = {m = 2.0, c = 0.8, k = 2.0}\n", "")  # fmt: skip
    (project / "s.toml").write_text(text)
    done = run_mfsmc("run", "project/s.toml", "--json", cwd=tmp_path)  # from the parent of its folder
    assert done.returncode == 0, done.stderr
    tuned = run_mfsmc("tune", "project/s.toml", "--budget", "4", "--out", "tuned", cwd=tmp_path)
    assert tuned.returncode == 0, tuned.stderr
    assert 'function = "../project/my_plant.py:drift"' in (tmp_path / "tuned" / "tuned.toml").read_text()
    again = run_mfsmc("run", "tuned.toml", "--json", cwd=tmp_path / "tuned")  # from its own folder
    assert again.returncode == 0, again.stderr
    (tmp_path / "s.toml").write_text(text.replace("my_plant:drift", "elsewhere:drift"))
    gone = run_mfsmc("run", "s.toml", cwd=tmp_path)
    assert gone.returncode == 2 and "no module 'elsewhere' in the scenario file's folder" in gone.stderr
    assert "nor among the installed packages" in gone.stderr and "Traceback" not in gone.stderr


def test_help_points_at_the_pages_that_document_the_keys_and_list_aligns_its_columns() -> None:
    for command, page in (("run", "docs/guide/scenarios.md"), ("compare", "docs/guide/league.md")):
        code, out, _ = invoke(command, "--help")
        assert code == 0 and page in out and "README" not in out
    out = run_mfsmc("list", cwd=Path.cwd()).stdout  # a process of its own: no law another test registered
    laws = [line for line in out.split("Laws (")[1].splitlines()[1:] if line.strip()]
    names = {len(line.split()[0]) for line in laws}
    descriptions = {len(line) - len(line[2 + len(line.split()[0]) :].lstrip()) for line in laws}
    assert len(descriptions) == 1 and len(names) > 1  # names of different lengths, descriptions in one column


def test_a_run_that_does_not_track_says_so_with_the_likely_cause(tmp_path: Path) -> None:
    held = SCENARIO.replace("[simulation]", "[actuator]\nlimits = [-0.3, 0.3]\n\n[simulation]")
    (tmp_path / "s.toml").write_text(held)
    code, out, _ = invoke("run", str(tmp_path / "s.toml"))
    assert code == 0
    line = next(line for line in out.splitlines() if line.startswith("failed:"))
    assert "did not track: max |x − x_d| after settling" in line and "> the tolerance 0.1 " in line  # sin(πt/2) over 2 s spans 0 … 1
    assert "likely: the input sat at the actuator's limits" in line
    code, out, _ = invoke("run", str(tmp_path / "s.toml"), "--json")
    doc = json.loads(out)
    assert doc["metrics"]["failed"] and not doc["metrics"]["diverged"] and doc["failure"] is None
