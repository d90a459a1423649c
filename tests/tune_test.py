"""``mfsmc tune``: the league's tuner on a scenario, written back as a scenario file that runs as tuned."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from mfsmc.cli.main import cli
from mfsmc.scenarios import load_scenario, parse_scenario
from mfsmc.tuning import tune_scenario

POOR = """\
[plant]
builtin = "mck-linear"

[reference]
amplitude = 0.8
omega = 2.0

[controller]   # deliberately poor: a slow surface, b̄ six times b
law = "model_free"
lam = 1.0
eta = 0.1
K = 0.1
input_gain = 3.0
switching = "boundary_layer"

[actuator]
limits = [-12.0, 12.0]

[simulation]
t_final = 3.0
ts = 1e-3
x0 = [0.5, 0.0]
"""


@pytest.fixture
def poor(tmp_path: Path) -> Path:
    path = tmp_path / "poor.toml"
    path.write_text(POOR, encoding="utf-8")
    return path


def test_a_poor_scenario_is_improved_and_the_tuned_file_runs_as_tuned(poor: Path, tmp_path: Path) -> None:
    result = tune_scenario(load_scenario(poor), budget=20)
    assert result.improvement > 100  # measured: about 400×
    assert result.after.metrics["max_abs_error"][0] < 0.05 * result.before.metrics["max_abs_error"][0]
    assert result.after.table["switching"] == "boundary_layer" and result.after.table["eta"] == 0.1  # kept
    assert set(result.after.table) - {"law", "eta", "switching"} == set(result.ranges)
    for name, (lo, hi) in result.ranges.items():
        assert lo <= result.after.table[name] <= hi * (1 + 1e-12)
    written = result.write(tmp_path)
    assert [p.name for p in written] == ["tuned.toml", "tune.json", "before-after.png"]
    tuned = load_scenario(tmp_path / "tuned.toml")  # everything else of the scenario is still there
    assert tuned.actuator is not None and tuned.actuator.limits == (-12.0, 12.0) and tuned.x0 == (0.5, 0.0)
    again = tuned.run(record_every=0).metrics
    for key in ("max_abs_error", "iae", "u_total_variation"):
        assert again[key] == pytest.approx(result.after.metrics[key], rel=1e-12)
    doc = json.loads((tmp_path / "tune.json").read_text())
    assert doc["after"]["cost"] == pytest.approx(result.after.cost) and doc["improvement"] > 100


def test_the_same_seed_gives_the_same_file_and_the_search_never_ends_worse(poor: Path) -> None:
    scenario = load_scenario(poor)
    a, b = tune_scenario(scenario, budget=8, seed=3), tune_scenario(scenario, budget=8, seed=3)
    assert a.tuned_toml() == b.tuned_toml()
    good = parse_scenario({**tomllib.loads(POOR), "controller": {**a.after.table}}, default_id="good")
    again = tune_scenario(good, budget=4)  # starting from tuned gains, a tiny budget cannot make it worse
    assert again.after.cost <= again.before.cost


def test_another_law_on_the_scenario_keeps_its_limits(poor: Path) -> None:
    result = tune_scenario(load_scenario(poor), law="tdc", budget=12)
    assert result.after.table["law"] == "tdc" and "switching" not in result.after.table
    assert sorted(result.ranges) == ["input_gain", "lam", "reaching_gain"]
    assert result.improvement > 10


def test_bad_input_is_named(poor: Path) -> None:
    slotine = load_scenario(str(Path(__file__).resolve().parents[1] / "src/mfsmc/scenarios/thesis/mb-slotine-sign.toml"))
    with pytest.raises(ValueError, match="its law must be one of .* pick one with --law"):
        tune_scenario(slotine)
    with pytest.raises(ValueError, match="law must be one of"):
        tune_scenario(load_scenario(poor), law="computed_torque")
    with pytest.raises(ValueError, match="budget must be"):
        tune_scenario(load_scenario(poor), budget=2)


def test_mfsmc_tune_says_how_much_it_gained_and_refuses_bad_input(poor: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["tune", str(poor), "--budget", "8", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "x lower" in r.output and r.output.startswith("model_free on poor: cost 1.454 -> ")
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["before-after.png", "tune.json",
                                                                                   "tuned.toml"]  # fmt: skip
    for bad in (["--budget", "2"], ["--law", "slotine"], ["no-such.toml"]):
        fresh = tmp_path / "bad"
        args = ["tune", str(poor), *bad] if bad[0].startswith("--") else ["tune", *bad]
        r = CliRunner().invoke(cli, [*args, "--out", str(fresh)])
        assert r.exit_code == 2 and "Traceback" not in r.output and not fresh.exists(), (bad, r.output)
    slotine = CliRunner().invoke(cli, ["tune", "mb-slotine-sign", "--out", str(tmp_path / "s")])
    assert slotine.exit_code == 2 and "pick one with --law" in slotine.output
