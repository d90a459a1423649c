"""Studies, Monte Carlo variation and the scenario tables of the realism features."""

from __future__ import annotations

import json
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import mfsmc
from mfsmc.cli.main import cli
from mfsmc.scenarios import ScenarioError, parse_scenario
from mfsmc.studies import STUDIES, run_study
from mfsmc.variation import Distribution, monte_carlo

BASE = """
[plant]
builtin = "mck-linear"
[controller]
lam = 20.0
eta = 0.1
[simulation]
t_final = 1.5
ts = 1e-4
settle = 0.5
"""


@pytest.mark.parametrize("name", list(STUDIES))
def test_each_study_finds_something_in_one_line(name: str) -> None:
    result = run_study(name, quick=True)
    assert result.finding and "\n" not in result.finding
    assert result.figures
    json.dumps(result.as_dict(), allow_nan=False)


def test_gain_study_puts_the_limit_at_two() -> None:
    data = run_study("gain", quick=True).data
    assert data["last_stable"] < 2.0 <= data["first_unstable"]
    assert all(row["diverged"] == (row["ratio"] >= 2.0) for row in data["rows"])


def test_sampling_study_fits_a_positive_slope() -> None:
    slopes = run_study("sampling", quick=True).data["slopes"]
    assert 0.5 < slopes["sign"] < 2.5 and 0.5 < slopes["boundary_layer"] < 2.5


def test_study_command_writes_json_and_figures(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["study", "delay", "--quick", "--json", "--out", str(tmp_path / "d")])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["study"] == "delay" and doc["finding"]
    assert (tmp_path / "d" / "study.json").exists() and (tmp_path / "d" / "delay.png").exists()


def test_monte_carlo_is_seeded_and_b_follows_m() -> None:
    ctrl = mfsmc.ModelFreeSMC(2, 20.0, 0.1)

    def run(p: mfsmc.Plant) -> mfsmc.SimulationResult:
        return mfsmc.simulate(p, ctrl, mfsmc.Sine(), 1.0, 1e-4, settle=0.5)

    dists = {"m": Distribution("uniform", low=1.5, high=2.5), "c": Distribution("normal", mean=0.8, std=0.05)}
    a = monte_carlo(mfsmc.mck_linear(), run, dists, runs=6, seed=4)
    b = monte_carlo(mfsmc.mck_linear(), run, dists, runs=6, seed=4)
    np.testing.assert_array_equal(a.draws["m"], b.draws["m"])
    assert [m["max_abs_error"] for m in a.metrics] == [m["max_abs_error"] for m in b.metrics]
    spread = a.spread()
    errs = [m["max_abs_error"][0] for m in a.metrics]
    assert spread["max_abs_error"][0]["max"] == max(errs) and spread["max_abs_error"][0]["min"] == min(errs)
    assert spread["runs"] == 6 and spread["diverged"] == 0
    assert mfsmc.mck_linear().with_params(m=4.0).gain == 0.25  # a built-in's b = 1/m follows m


def test_distribution_rejects() -> None:
    with pytest.raises(ValueError, match=r"uniform needs low < high"):
        Distribution("uniform", low=2.0, high=1.0)
    with pytest.raises(ValueError, match=r"dist must be 'uniform', 'normal' or 'loguniform'"):
        Distribution("beta")
    with pytest.raises(ValueError, match=r"variation names unknown parameter\(s\) \['mass'\]"):
        monte_carlo(mfsmc.mck_linear(), lambda p: None, {"mass": Distribution("uniform", low=1, high=2)}, 2)  # type: ignore[arg-type,return-value]


def test_realism_tables_build_the_objects() -> None:
    text = BASE + """
[sensor]
noise_std = [0.0, 1e-6, 0.0]
seed = 3
measured_up_to = 1
estimator = "filtered"
cutoff = 150.0
[actuator]
limits = [-6.0, 6.0]
lag = 0.001
[disturbance]
kind = "step"
amplitude = 0.5
time = 0.7
[variation]
runs = 3
params = {gain = {dist = "uniform", low = 0.4, high = 0.6}}
"""
    sc = parse_scenario(tomllib.loads(text.replace("settle = 0.5", "settle = 0.5\ncomputation_delay = 1")))
    assert sc.sensor.estimator_used == mfsmc.FilteredDifference(150.0)
    assert sc.actuator.limits == (-6.0, 6.0) and sc.actuator.lag == 0.001
    assert isinstance(sc.disturbance, mfsmc.StepDisturbance) and sc.computation_delay == 1
    r = sc.run()
    assert not r.diverged and r.info["computation_delay"] == 1
    assert r.u[0] == 0.0 and np.abs(np.diff(r.u)).max() < np.abs(np.diff(r.u_commanded)).max()  # the lag smooths
    mc = sc.run_variation()
    assert mc is not None and len(mc.metrics) == 3 and 0.4 <= mc.draws["gain"].min()


@pytest.mark.parametrize(
    ("extra", "where"),
    [
        ('[sensor]\nestimator = "kalman"\n', "sensor.estimator"),
        ('[sensor]\nnoise_std = -1.0\n', "sensor.noise_std"),
        ('[sensor]\nestimator = "filtered"\n', "sensor: estimator 'filtered' needs cutoff"),
        ('[actuator]\nfeedback = "both"\n', "actuator.feedback"),
        ('[actuator]\nlimits = [1.0, -1.0]\n', "actuator: limits must have lo < hi"),
        ('[disturbance]\namplitude = 1.0\n', "disturbance.kind: missing"),
        ('[disturbance]\nkind = "sine"\namplitude = 1.0\n', "disturbance.frequency: missing"),
        ('[disturbance]\nkind = "function"\nfunction = "nowhere:d"\n', "disturbance.function: no module 'nowhere' in the"),
        ('[variation]\nruns = 0\nparams = {}\n', "variation.runs"),
        ('[variation]\nruns = 2\nparams = {k = {dist = "normal", mean = 1.0}}\n', "variation: params.k: normal needs mean and std"),
    ],
)
def test_bad_realism_tables(extra: str, where: str) -> None:
    with pytest.raises(ScenarioError, match=rf"^s\.toml: {where}"):
        parse_scenario(tomllib.loads(BASE + extra), "s.toml")


def test_run_prints_the_variation_spread(tmp_path: Path) -> None:
    path = tmp_path / "mc.toml"
    path.write_text(BASE + '[variation]\nruns = 4\nseed = 1\nparams = {m = {dist = "uniform", low = 1.8, high = 2.2}}\n')
    result = CliRunner().invoke(cli, ["run", str(path), "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["variation"]["runs"] == 4 and doc["variation"]["max_abs_error"][0]["count"] == 4
    table = CliRunner().invoke(cli, ["run", str(path)])
    assert "variation: 4 runs, 0 diverged" in table.stdout and "max_abs_error[0]" in table.stdout


def test_a_batchable_variation_runs_batched_with_the_one_by_one_numbers() -> None:
    text = (BASE + '[disturbance]\nkind = "sine"\namplitude = 0.5\nfrequency = 2.0\n'
            '[variation]\nruns = 12\nseed = 5\n'
            'params = {m = {dist = "uniform", low = 1.0, high = 3.0}, gain = {dist = "uniform", low = 0.3, high = 3.0}}\n')
    sc = parse_scenario(tomllib.loads(text))
    assert sc.batchable
    with pytest.warns(mfsmc.TDEStabilityWarning, match="5 of 12 cells"):
        batched = sc.run_variation()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)  # one per unstable draw
        one_by_one = monte_carlo(sc.plant, lambda p: sc.run(plant=p),
                                 {k: Distribution(**d.model_dump()) for k, d in sc.variation.params.items()}, 12, seed=5)
    assert batched is not None
    assert 0 < sum(m["diverged"] for m in one_by_one.metrics) < 12  # b/b̄ up to 3 crosses the TDE limit 2
    for b, s in zip(batched.metrics, one_by_one.metrics, strict=True):
        assert b["diverged"] == s["diverged"] and b["max_abs_error"] == s["max_abs_error"] and b["u_max"] == s["u_max"]


def test_a_studys_rows_say_which_runs_failed() -> None:
    from mfsmc.studies.studies import gain_study

    rows = gain_study(quick=True).data["rows"]
    assert all("failed" in row for row in rows)
    assert all(row["failed"] for row in rows if row["diverged"])
    assert not any(row["failed"] for row in rows if 0.5 <= row["ratio"] <= 1.5)


def test_a_monte_carlo_summary_counts_the_runs_that_did_not_track() -> None:
    ctrl = mfsmc.ModelFreeSMC(2, 20.0, 0.1)
    limits = mfsmc.Actuator(limits=(-3.0, 3.0))  # x_d = sin(πt/2) needs |u| ≈ |k − m·(π/2)²|: the heavy draws cannot

    def run(p: mfsmc.Plant) -> mfsmc.SimulationResult:
        return mfsmc.simulate(p, ctrl, mfsmc.Sine(), 2.0, 1e-3, actuator=limits)

    mc = monte_carlo(mfsmc.mck_linear(), run, {"m": Distribution("uniform", low=0.2, high=8.0)}, runs=8, seed=1)
    spread = mc.spread()
    failed = [m["failed"] for m in mc.metrics]
    assert spread["failed"] == sum(failed) == mc.failed and 0 < spread["failed"] < 8 and spread["diverged"] == 0
    assert "tracked" not in spread and "tolerance" not in spread  # counted, not spread
