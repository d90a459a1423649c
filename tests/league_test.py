"""The league: fair tuning, evaluation on what was not tuned on, the ranking, its files and its errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from click.testing import CliRunner

import mfsmc
from mfsmc.cli.main import cli
from mfsmc.league import run
from mfsmc.league.report import league
from mfsmc.league.run import (
    build_law,
    build_plant,
    rank,
    references,
    samples_per_pair,
    summarise,
)
from mfsmc.league.suite import parse_suite
from mfsmc.tuning.search import DIVERGED_COST, score

SMALL = {
    "league": {"ts": 1e-3, "t_final": 2.0, "settle": 0.5},
    "tuning": {"evaluations": 8, "t_final": 1.0, "weight": 1e-4, "seed": 3},
    "conditions": {"draws": 4, "noise_seeds": 2},
    "plant": [{"name": "mck", "builtin": "mck-linear", "u_limit": 30.0}],
    "law": [
        {"name": "tdc", "law": "tdc", "tune": {"lam": [1.0, 50.0], "reaching_gain": [0.1, 50.0], "input_gain": [0.2, 5.0]}},
        {"name": "pid", "law": "pid", "tune": {"kp": [1.0, 1e3], "ki": [0.1, 10.0], "kd": [1.0, 1e2]}},
    ],
}


@pytest.fixture(scope="module")
def small() -> dict:
    return league(parse_suite(SMALL, "small"))


def test_every_law_gets_the_same_budget_and_its_reported_cost_is_a_fresh_runs(small: dict) -> None:
    suite = parse_suite(SMALL, "small")
    entry = suite.plants[0]
    plant = build_plant(entry)
    for r in small["results"]:
        assert r["tuned"]["evaluations"] == 8
        law = next(a for a in suite.laws if a.name == r["law"])
        for name, value in r["tuned"]["gains"].items():
            lo, hi = law.tune[name]
            assert lo <= value <= hi * (1 + 1e-12)
        ctrl = build_law(law, plant, entry, r["tuned"]["gains"])
        run = mfsmc.simulate(plant, ctrl, references(entry, plant), 1.0, 1e-3, settle=0.5,
                             actuator=mfsmc.Actuator(limits=(-30.0, 30.0)))  # fmt: skip
        assert score(run.metrics, 1.0, 1e-4) == pytest.approx(r["tuned"]["cost"], rel=1e-9)


def test_the_evaluation_runs_every_condition_with_its_draws(small: dict) -> None:
    for r in small["results"]:
        c = r["conditions"]
        assert [c[k]["runs"] for k in ("nominal", "variation", "noise", "step", "sine", "tight")] == [1, 4, 2, 1, 1, 1]
        assert len(r["spread"]) == 4
        assert c["nominal"]["max_error_median"] == c["nominal"]["max_error_p95"]  # one run: its own median


def test_the_league_is_reproducible(small: dict) -> None:
    again = league(parse_suite(SMALL, "small"))
    assert again["results"] == small["results"] and again["ranking"] == small["ranking"]


def test_summaries_by_hand() -> None:
    runs = [{"diverged": False, "failed": False, "max_abs_error": [v, 0, 0], "rms_error": [v / 2, 0, 0],
             "u_total_variation": 10 * v, "u_max": 1.0} for v in (1.0, 2.0, 3.0)]  # fmt: skip
    runs += [{"diverged": True, "failed": True}, {"diverged": False, "failed": True, "max_abs_error": [9.0, 0, 0]}]
    s = summarise(runs)
    assert s["runs"] == 5 and s["diverged"] == 0.2 and s["failed"] == 0.4  # a run that did not track failed too
    assert s["max_error_median"] == 2.0 and s["rms_median"] == 1.0 and s["tv_median"] == 20.0
    assert s["max_error_p95"] == pytest.approx(2.9)  # linear interpolation between 2 and 3


def test_the_ranking_puts_failure_first_then_the_median_error() -> None:
    def result(law: str, failed: float, err: float | None) -> dict:
        summary = {"failed": failed, "max_error_median": err}
        return {"plant": "p", "law": law, "conditions": {c: summary for c in
                ("nominal", "variation", "noise", "step", "sine", "tight")}}  # fmt: skip

    results = [result("a", 0.0, 1e-3), result("b", 0.1, 1e-9), result("c", 0.0, 1e-6), result("d", 1.0, None),
               {"plant": "p", "law": "e", "skipped": "runs one channel"}]  # fmt: skip
    r = rank(results, ["p"], ["a", "b", "c", "d", "e"])
    assert r["places"]["p"]["nominal"] == ["c", "a", "b", "d"]
    assert [e["law"] for e in r["overall"]] == ["c", "a", "b", "d"]
    assert r["overall"][0]["mean_place"] == 1.0 and r["overall"][0]["ran_in"] == 6


def test_a_diverged_run_costs_more_than_any_finished_one() -> None:
    early = {"diverged": True, "t_diverged": 0.1}
    late = {"diverged": True, "t_diverged": 0.9}
    assert score(early, 1.0, 1e-4) > score(late, 1.0, 1e-4) >= DIVERGED_COST


def test_single_channel_laws_run_on_each_joint_and_a_law_that_cannot_run_is_left_out() -> None:
    data = {**SMALL, "plant": [{"name": "arm", "builtin": "two-link-arm", "u_limit": 80.0,
                                "references": [{"amplitude": 0.5}, {"amplitude": 0.5, "offset": 1.5707963267948966}]}],
            "law": [SMALL["law"][1], {"name": "smc", "law": "model_free", "fixed": {"eta": 0.1},
                                      "tune": {"lam": [5.0, 40.0], "K": [0.1, 1.0], "input_gain": [0.5, 5.0]}}]}  # fmt: skip
    data["law"].append({"name": "ct", "law": "computed_torque", "tune": {"lam": [1.0, 100.0]}})
    doc = league(parse_suite(data, "arm"))
    by = {r["law"]: r for r in doc["results"]}
    assert by["ct"]["skipped"] == "its model is of one channel"
    assert not by["smc"]["conditions"]["nominal"]["diverged"]
    assert by["pid"]["tuned"]["evaluations"] == 8  # a PID on each joint, the same gains
    assert {e["law"] for e in doc["ranking"]["overall"]} == {"smc", "pid"}


def test_compare_quick_writes_the_league_and_its_reports(tmp_path: Path) -> None:
    """The default suite, --quick, from the command line: every plant and law of the shipped league."""
    out = tmp_path / "league"
    res = CliRunner().invoke(cli, ["compare", "--quick", "--out", str(out), "--jobs", "2", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output.strip().splitlines()[-1])
    laws = {e["law"] for e in doc["ranking"]}
    assert laws == {"smc-sign", "smc-sat", "super-twisting", "tdc", "ipid", "pid", "computed-torque"}
    saved = json.loads((out / "league.json").read_text())
    assert {p["name"] for p in saved["suite"]["plant"]} >= {"mck-linear", "third-order", "mck-light", "two-link-arm"}
    assert all(math.isfinite(r["tuned"]["cost"]) for r in saved["results"] if "skipped" not in r)
    assert (out / "report.md").read_text().startswith("# The league")
    assert "data:image/png;base64" in (out / "report.html").read_text()
    assert (out / "figures" / "spread-two-link-arm.png").stat().st_size > 1000
    assert saved["compiled"] is False and "in pure Python" in (out / "report.md").read_text()


def test_on_a_dask_cluster_the_league_is_the_same(small: dict) -> None:
    """Two local Dask workers run the pairs: the same gains, results and ranking as in one process."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:  # fmt: skip
        on_dask = league(parse_suite(SMALL, "small"), pool=client.get_executor())
    assert on_dask["results"] == small["results"] and on_dask["ranking"] == small["ranking"]


@pytest.mark.slow
def test_compare_quick_on_a_dask_cluster_from_the_command_line(tmp_path: Path) -> None:
    """The default suite, --quick, with --dask-local 2 and with --jobs 2: the same gains and ranking."""
    runs = []
    for where, flags in (("local", ["--jobs", "2"]), ("on-dask", ["--dask-local", "2"])):
        res = CliRunner().invoke(cli, ["compare", "--quick", "--out", str(tmp_path / where), *flags, "--json"])
        assert res.exit_code == 0, res.output
        runs.append(json.loads(res.output.strip().splitlines()[-1]))
    assert runs[0]["ranking"] == runs[1]["ranking"] and runs[0]["tuned"] == runs[1]["tuned"]


@pytest.mark.parametrize(
    ("suite", "where"),
    [
        ('[[law]]\nname = "x"\nlaw = "no-such-law"\ntune = {lam = [1.0, 2.0]}\n', "law[7] (x)"),
        ('[tuning]\nbudget = 3\n', "tuning.budget"),
        ('[[law]]\nname = "pid"\nlaw = "pid"\ntune = {kp = [-1.0, 2.0]}\n', "law[0].tune.kp[0]"),
        ('[[law]]\nname = "ipid"\nlaw = "ipid"\nfixed = {alpha = 0.0}\ntune = {kp = [1.0, 2.0]}\n', "law[4] (ipid)"),
        ('[[plant]]\nname = "m"\nbuiltin = "mck-linear"\nu_limit = 5.0\nparams = {mass = 1.0}\n', "plant[7]"),
    ],
)
def test_a_bad_suite_is_one_line_exit_2_and_nothing_written(tmp_path: Path, suite: str, where: str) -> None:
    path = tmp_path / "suite.toml"
    path.write_text(suite)
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["compare", str(path), "--quick", "--out", str(out)])
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.startswith("mfsmc: error")]
    assert len(lines) == 1 and where in lines[0], res.output
    assert not out.exists()


def test_a_short_suite_runs_in_python_and_gives_the_compiled_numbers(monkeypatch: pytest.MonkeyPatch) -> None:
    one = {**SMALL, "law": SMALL["law"][:1]}
    suite = parse_suite(one, "one")
    assert samples_per_pair(suite) == 8 * 1001 + (1 + 4 + 2 + 3) * 2001
    slow = league(suite)
    monkeypatch.setattr(run, "COMPILE_S_PER_PAIR", 0.0)  # any suite now pays for compiling
    fast = league(suite)
    assert slow["compiled"] is False and fast["compiled"] is True
    (a,), (b,) = fast["results"], slow["results"]
    assert b["tuned"]["gains"] == pytest.approx(a["tuned"]["gains"], rel=1e-9)
    for name, summary in a["conditions"].items():
        assert b["conditions"][name] == pytest.approx(summary, rel=1e-9), name
