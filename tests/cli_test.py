"""The command line end to end, in temporary directories, on short horizons."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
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
    assert html.count("data:image/png;base64,") == sum(10 if not c.startswith(("mf-lin1", "mf-non1")) else 8 for c in THESIS_CASES)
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
    out.mkdir()
    (out / "old.txt").write_text("previous report")
    assert main_exit("reproduce", "--out", str(out), "--cases", "nope") == 2
    assert (out / "old.txt").exists()  # untouched by a failed run
    assert main_exit("reproduce", "--out", str(out), "--cases", "mf-lin1-bl", "--t-final", "1", "--no-figures", "--jobs", "1") == 0
    assert not (out / "old.txt").exists() and (out / "summary.json").exists()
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
    assert {p.name for p in (tmp_path / "o").iterdir()} == {"run.csv", "run.npz", "metrics.json", "figures"}
    assert len(list((tmp_path / "o" / "figures").glob("*.png"))) == 10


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
    ("bad switching", SCENARIO.replace('"boundary_layer"', '"tanh"'), "controller.switching: input should be 'sign', 'sat' or 'boundary_layer'"),
    ("toml syntax", SCENARIO.replace("lam = 20.0", "lam = = 20"), "re:TOML syntax error: .*line 12, column 7"),
    ("no import", SCENARIO.replace('builtin = "mck-linear"', 'function = "no_such_module:f"\norder = 2').replace(
        "params = {m = 2.0, c = 0.8, k = 2.0}\n", ""), "plant.function: cannot import module 'no_such_module'"),
    ("unknown plant", SCENARIO.replace("mck-linear", "mck"), "plant.builtin: must be one of"),
    ("x0 length", SCENARIO.replace("settle = 0.5", "settle = 0.5\nx0 = [0.0]"), "simulation.x0: must hold 2 values"),
]


@pytest.mark.parametrize(("name", "text", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_scenarios_get_one_line_and_exit_2(name: str, text: str, message: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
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
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["bad.toml"]  # nothing half-written


def test_list_names_cases_and_plants() -> None:
    code, out, _ = invoke("list")
    assert code == 0
    for case_id in THESIS_CASES:
        assert case_id in out
    assert "mck-linear" in out and "m = 2, c = 0.8, k = 2" in out


@pytest.mark.parametrize("command", ["reproduce", "run", "list", "bench"])
def test_help_is_complete(command: str) -> None:
    code, out, _ = invoke(command, "--help")
    assert code == 0 and "Usage: " in out and "--help" in out


def test_bench_json_runs(tmp_path: Path) -> None:
    code, out, _ = invoke("bench", "--repeats", "1", "--python-steps", "200", "--no-c", "--json")
    assert code == 0
    report = json.loads(out)
    assert report["steps"] == 300_000 and report["compiled_ns_per_step"] > 0 and report["c_fresh_ns_per_step"] is None
