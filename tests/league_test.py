"""The league: plant-scaled designs, fair tuning, realistic sensing, conditions that bite, scores and ranking."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import mfsmc
from mfsmc.cli.main import cli
from mfsmc.league import design, run
from mfsmc.league.report import league
from mfsmc.league.run import Run, build_law, references, samples_per_pair, setup, tune
from mfsmc.league.scores import FAILED_COST, overall, rank_table, record, summarise
from mfsmc.league.suite import parse_suite

TDC = {"name": "tdc", "law": "tdc",
       "tune": {"lam": [1e-3, 0.1], "reaching_gain": [1e-3, 0.1], "input_gain": [0.3, 3.0], "cutoff": [1e-2, 0.3]}}  # fmt: skip
PID = {"name": "pid", "law": "pid", "design": "poles", "fixed": {"derivative": "measured"},
       "tune": {"pole": [1e-3, 0.1], "input_gain": [0.3, 3.0], "cutoff": [1e-2, 0.3]}}  # fmt: skip
PID_FF = {**PID, "name": "pid-ff", "fixed": {"derivative": "measured", "feedforward": True}}
SIGN = {"name": "sign", "family": "model-free", "law": "model_free", "fixed": {"eta": 1e-8, "switching": "sign"},
        "tune": {"lam": [1e-3, 0.1], "K": [1e-5, 1e-2], "reaching_gain": [1e-3, 0.1], "input_gain": [0.3, 3.0]}}  # fmt: skip
SAT = {**SIGN, "name": "sat", "fixed": {"eta": 1e-8, "switching": "sat"},
       "tune": {**SIGN["tune"], "phi": [1e-1, 1e2]}}  # fmt: skip
SMALL = {
    "league": {"ts": 1e-3, "t_final": 2.0, "settle": 0.5},
    "tuning": {"evaluations": 8, "t_final": 1.0, "seed": 3},
    "conditions": {"draws": 3, "noise_seeds": 2},
    "budget": {"plant": "mck", "evaluations": [8, 12]},
    "plant": [{"name": "mck", "builtin": "mck-linear", "u_limit": 30.0}],
    "law": [TDC, PID, SIGN, SAT],
}


@pytest.fixture(scope="module")
def small() -> dict:
    return league(parse_suite(SMALL, "small"))


def test_pid_gains_from_poles_place_the_poles_of_the_nominal_loop() -> None:
    """A hand design: a triple pole at −a on x'' = b̄·u gives s³ + b̄k_d s² + b̄k_p s + b̄k_i = (s + a)³."""
    a, bbar = 40.0, 0.25
    g = design.pole_gains("pid", 2, a, bbar)
    assert g == pytest.approx({"kp": 3 * a * a / bbar, "ki": a**3 / bbar, "kd": 3 * a / bbar}, rel=1e-15)
    roots = np.roots([1.0, bbar * g["kd"], bbar * g["kp"], bbar * g["ki"]])
    assert roots.real == pytest.approx([-a] * 3, rel=1e-4) and abs(roots.imag).max() < 1e-2 * a
    pi = design.pole_gains("pid", 1, a, bbar)  # x' = b̄·u: s² + b̄k_p s + b̄k_i = (s + a)²
    assert np.roots([1.0, bbar * pi["kp"], bbar * pi["ki"]]) == pytest.approx([-a, -a], rel=1e-6)
    # The suite's relative values: a pole of 0.004/Ts and b̄ = 0.5·b on a plant with b = 0.5 (m = 2).
    plant = mfsmc.mck_linear(m=2.0)
    entry = parse_suite({**SMALL, "plant": [{"name": "m2", "builtin": "mck-linear", "params": {"m": 2.0},
                                             "u_limit": 30.0}], "budget": {}}, "m2").plants[0]  # fmt: skip
    law = parse_suite(SMALL, "small").laws[1]
    ctrl, cutoffs = build_law(law, plant, entry, {"pole": 0.004, "input_gain": 0.5, "cutoff": 0.1},
                              design.scales(plant, [references(entry, plant)], 1e-4, 30.0))  # fmt: skip
    want = design.pole_gains("pid", 2, 40.0, 0.25)
    assert (ctrl.kp, ctrl.ki, ctrl.kd) == pytest.approx((want["kp"], want["ki"], want["kd"]), rel=1e-12)
    assert ctrl.derivative_filter == pytest.approx(1000.0) and cutoffs == [None]  # PID's cutoff: its D filter


def test_pid_ff_is_pid_when_the_reference_has_no_highest_derivative() -> None:
    """x_d = a ramp: x_d'' = 0, so the feed-forward adds nothing, bit for bit; on a sine it helps."""
    plant = mfsmc.mck_linear()
    pid, ff = mfsmc.PID(400.0, 2000.0, 40.0), mfsmc.PID(400.0, 2000.0, 40.0, feedforward=1.0)
    ramp = mfsmc.Polynomial([0.0, 0.5])
    a, b = (mfsmc.simulate(plant, law, ramp, 2.0, 1e-3) for law in (pid, ff))
    assert np.array_equal(a.u, b.u) and np.array_equal(a.x, b.x)
    sa, sb = (mfsmc.simulate(plant, law, mfsmc.Sine(), 4.0, 1e-3) for law in (pid, ff))
    assert sb.metrics["max_abs_error"][0] < 0.5 * sa.metrics["max_abs_error"][0]


@pytest.mark.parametrize("integral", [False, True])
def test_computed_torque_on_the_arm_with_the_exact_model_gives_the_designed_error(integral: bool) -> None:
    """From an offset, each joint's error follows (d/dt + λ)^2 e = 0 (with the integral, (d/dt + λ)^3 ∫e = 0)."""
    arm = mfsmc.two_link_arm()
    entry = parse_suite({**SMALL, "plant": [{"name": "arm", "builtin": "two-link-arm", "u_limit": 1e6}], "budget": {}}, "a").plants[0]
    fhat, ghat = run.nominal_model(arm)
    lam, e0 = 20.0, (0.05, -0.03)
    ct = mfsmc.ComputedTorque(arm.order, fhat, ghat, lam=lam, integral=integral)
    refs = references(entry, arm)
    x0 = np.concatenate([np.array(r.derivatives(0.0, 2)[:2]) + [e, 0.0] for r, e in zip(refs, e0, strict=True)])
    res = mfsmc.simulate(arm, ct, refs, 0.6, 1e-4, x0=x0)
    t = res.t
    for c, e in enumerate(e0):
        if integral:  # ∫e = (A + B t + C t²) e^{−λt} with ∫e(0) = 0, e(0) = e0, ė(0) = 0
            B = e
            C = lam * e  # from ë(0) = 0
            want = (B + 2 * C * t - lam * (B * t + C * t * t)) * np.exp(-lam * t)
        else:
            want = e * (1.0 + lam * t) * np.exp(-lam * t)
        got = res.channels[c].error[:, 0]
        assert np.abs(got - want).max() < 3e-3 * abs(e), c


def test_relative_ranges_serve_an_input_gain_50_times_or_a_50th_of_the_default() -> None:
    """The same relative ranges on mck with m = 1/50 (b = 50) and m = 50 (b = 1/50), the actuator sized to the
    plant (the same b·u_limit): nothing ends on an edge, and both track."""
    plants = [{"name": f"b{tag}", "builtin": "mck-linear", "params": {"m": m, "c": 0.8 * m, "k": 2.0 * m},
               "u_limit": 30.0 * m} for tag, m in (("50", 0.02), ("1/50", 50.0))]  # fmt: skip
    suite = parse_suite({**SMALL, "plant": plants, "tuning": {"evaluations": 16, "t_final": 1.0, "seed": 3},
                         "budget": {"plant": ""}}, "b")  # fmt: skip
    for entry in suite.plants:
        for law in suite.laws[:2]:
            tuned = tune(suite, law, entry)
            assert tuned["at_edge"] == [], (entry.name, law.name, tuned)
            assert tuned["cost"] < 0.05, (entry.name, law.name, tuned)  # it tracks


def test_a_value_left_on_an_edge_widens_it_and_league_json_says_so() -> None:
    """A reaching gain held far too small: the first search leaves it on its high edge, which moves out ×10 for
    the rest of the budget; what is still on an edge at the end is listed (here nothing)."""
    weak = {**TDC, "tune": {**TDC["tune"], "reaching_gain": [1e-6, 1e-5]}}
    suite = parse_suite({**SMALL, "law": [weak], "budget": {"plant": ""},
                         "tuning": {"evaluations": 16, "t_final": 1.0, "seed": 3}}, "weak")  # fmt: skip
    tuned = tune(suite, suite.laws[0], suite.plants[0])
    assert "reaching_gain" in tuned["widened"] and tuned["ranges"]["reaching_gain"] == pytest.approx([1e-6, 1e-4])
    assert tuned["at_edge"] == [] and tuned["evaluations"] == 16


def test_a_family_shares_its_budget_and_is_one_entry(small: dict) -> None:
    by = {r["law"]: r for r in small["results"]}
    assert by["tdc"]["tuned"]["evaluations"] == by["pid"]["tuned"]["evaluations"] == 8
    assert by["sign"]["tuned"]["evaluations"] == by["sat"]["tuned"]["evaluations"] == 4  # 8 shared by two
    chosen = {c["family"]: c["law"] for c in small["ranking"]["chosen"]}
    assert chosen["model-free"] == min(("sign", "sat"), key=lambda n: by[n]["tuned"]["cost"])
    assert {e["law"] for e in small["ranking"]["overall"]} == {"tdc", "pid", "model-free"}
    for rows in small["ranking"]["tables"]["mck"].values():
        assert sorted(r["law"] for r in rows) == ["model-free", "pid", "tdc"]


def test_every_condition_runs_with_its_draws_and_tight_binds(small: dict) -> None:
    for r in small["results"]:
        c = r["conditions"]
        assert {k: c[k]["runs"] for k in run.CONDITIONS} == {"ideal": 1, "nominal": 2, "variation": 3, "step": 1,
                                                              "sine": 1, "tight": 1, "lag": 1, "reference": 1}  # fmt: skip
        assert len(r["spread"]) == 3
        assert c["tight"]["failed"] == 1.0 or c["tight"]["saturated_median"] > 0.01, r["law"]  # the limits bind
        assert all(lim > 0 for lim in r["tight_limits"])


def test_tight_binds_in_every_pair_of_the_default_suite_quick() -> None:
    """Its limits are 0.8 of the nominal run's peak slow |u|: every law spends time at them."""
    suite = parse_suite({**parse_suite_data_quick(), "budget": {"plant": ""}}, "quick")
    for entry in suite.plants[2:4]:
        for law in suite.laws:
            s = setup(entry, suite.league.ts)
            if run.applicable(law, s.plant):
                continue
            ctrl, cutoffs = build_law(law, s.plant, entry, run.midpoint(law, s.plant), s.scales)
            nominal = run.run(suite, s, ctrl, cutoffs, Run(seed=1), suite.league.t_final, False)
            limits = [suite.conditions.tight * v for v in nominal["u_peak"]]
            tight = run.run(suite, s, ctrl, cutoffs, Run(seed=2, limits=limits), suite.league.t_final, False)
            assert tight["failed"] or tight["saturated"] > 0.01, (entry.name, law.name, tight)


def parse_suite_data_quick() -> dict:
    from mfsmc.league.suite import read_suite

    data = read_suite(quick_run=True).as_data()
    return {k: v for k, v in data.items() if k != "source"}


def test_a_run_that_does_not_track_failed_and_is_never_ranked_by_its_error() -> None:
    plant = mfsmc.mck_linear()
    weak = mfsmc.PID(0.5, 0.0, 0.5)  # far too soft: bounded, but never near x_d
    res = mfsmc.simulate(plant, weak, mfsmc.Sine(), 3.0, 1e-3, actuator=mfsmc.Actuator(limits=(-30.0, 30.0)))
    r = record(res, [30.0], 1e-3, 0.05)
    assert r["failed"] and not r["diverged"] and r["max_error"] > 0.2  # 10 % of the range 2
    good = {"failed": False, "diverged": False, "cost": 0.01, "max_error": 0.01, "chatter": 1.0, "u_max": 1.0,
            "saturated": 0.0}  # fmt: skip
    line = summarise([r, good, good])
    assert line["failed"] == pytest.approx(1 / 3) and line["max_error_median"] == 0.01 and line["cost"] == 0.01
    assert line["score"] == 0.01  # the median over all three, the failed one at FAILED_COST
    assert summarise([r, r, good])["score"] == FAILED_COST


def test_record_by_hand() -> None:
    """The cost: the mean |x̃| after settle over the range, plus weight · chatter/u_limit."""
    plant = mfsmc.mck_linear()
    res = mfsmc.simulate(plant, mfsmc.TDC(2, 20.0, reaching_gain=20.0), mfsmc.Sine(), 3.0, 1e-3, settle=1.0)
    k = int(np.searchsorted(res.t, 1.0 - 1e-12))
    share = np.abs(res.error[k:, 0]).mean() / np.ptp(res.x_d[:, 0])
    u = res.u[k:]
    from scipy.ndimage import uniform_filter1d

    chat = np.abs(np.diff(u - uniform_filter1d(u, 51, mode="nearest"))).sum() / (1e-3 * (u.size - 1))
    r = record(res, [30.0], 1e-2, 0.05)
    assert r["error_share"] == pytest.approx(share, rel=1e-12) and r["chatter"] == pytest.approx(chat, rel=1e-12)
    assert r["cost"] == pytest.approx(share + 1e-2 * chat / 30.0, rel=1e-12)


def test_tables_rank_failure_first_then_the_cost_and_the_overall_by_log_ratio() -> None:
    def line(failed: float, cost: float | None, score: float) -> dict:
        return {"failed": failed, "cost": cost, "score": score, "max_error_median": cost, "max_error_p95": cost}

    rows = rank_table({"a": line(0.0, 1e-3, 1e-3), "b": line(0.1, 1e-9, 1e-9), "c": line(0.0, 1e-2, 1e-2)})
    assert [r["law"] for r in rows] == ["a", "c", "b"]
    assert [r["log_score"] for r in rows] == pytest.approx([6.0, 7.0, 0.0])
    other = rank_table({"a": line(0.0, 1e-3, 1e-3), "c": line(0.0, 1e-5, 1e-5)})
    ranked = overall({"p": {"x": rows, "y": other}}, ["a", "b", "c"])
    assert [e["law"] for e in ranked] == ["b", "c", "a"]  # mean log ratios 0, 3.5 and 4
    by = {e["law"]: e for e in ranked}
    assert by["a"]["mean_log_ratio"] == pytest.approx(4.0) and by["a"]["spread"] == pytest.approx(2.0)
    assert by["c"]["mean_place"] == 1.5 and by["b"]["ran_in"] == 1
    assert by["b"]["smallest_error_in"] == 1 and by["c"]["smallest_error_in"] == 1 and by["a"]["smallest_error_in"] == 0


def test_the_league_is_reproducible_and_has_a_budget_table(small: dict) -> None:
    again = league(parse_suite(SMALL, "small"))
    assert again["results"] == small["results"] and again["ranking"] == small["ranking"]
    assert [b["evaluations"] for b in small["budgets"]] == [8, 12]
    assert {e["law"] for e in small["budgets"][1]["overall"]} == {"tdc", "pid", "model-free"}


def test_the_arm_runs_per_joint_laws_computed_torque_and_its_scales() -> None:
    data = {**SMALL, "plant": [{"name": "arm", "builtin": "two-link-arm", "u_limit": 80.0,
                                "references": [{"amplitude": 0.5}, {"amplitude": 0.5, "offset": 1.5707963267948966}]}],
            "law": [PID, {"name": "ct", "law": "computed_torque", "design": "poles", "tune": {"pole": [1e-3, 0.1]}}],
            "budget": {"plant": ""}}  # fmt: skip
    suite = parse_suite(data, "arm")
    s = setup(suite.plants[0], 1e-3)
    B = s.plant.B(0.0, np.array([0.0, 0.0, math.pi / 2, 0.0]))
    assert [sc.b for sc in s.scales] == pytest.approx(np.diag(B).tolist(), rel=1e-12)
    ctrl, _ = build_law(suite.laws[0], s.plant, suite.plants[0], {"pole": 0.01, "input_gain": 1.0, "cutoff": 0.1},
                        s.scales)  # fmt: skip
    assert [law.kp for law in ctrl.channel_laws] == pytest.approx([300.0 / b for b in np.diag(B)], rel=1e-12)
    doc = league(suite)
    by = {r["law"]: r for r in doc["results"]}
    assert by["ct"]["conditions"]["ideal"]["failed"] == 0.0
    assert "ComputedTorque(order=(2, 2)" in by["ct"]["tuned"]["law"]


def test_a_short_suite_runs_in_python_and_gives_the_compiled_numbers(monkeypatch: pytest.MonkeyPatch) -> None:
    one = {**SMALL, "law": [TDC], "budget": {"plant": ""}}
    suite = parse_suite(one, "one")
    assert samples_per_pair(suite) == 8 * 1001 + (1 + 2 + 3 + 5) * 2001
    slow = league(suite)
    monkeypatch.setattr(run, "COMPILE_S_PER_PAIR", 0.0)  # any suite now pays for compiling
    fast = league(suite)
    assert slow["compiled"] is False and fast["compiled"] is True
    (a,), (b,) = fast["results"], slow["results"]
    assert b["tuned"]["gains"] == pytest.approx(a["tuned"]["gains"], rel=1e-9)
    for name, summary in a["conditions"].items():
        numbers = {k: v for k, v in summary.items() if k != "statistic"}
        assert {k: b["conditions"][name][k] for k in numbers} == pytest.approx(numbers, rel=1e-9, abs=1e-12), name


def test_compare_with_only_the_users_suite_writes_the_league(tmp_path: Path) -> None:
    """``include_default = false``: just the file's plants and laws; the reports and figures are written."""
    path = tmp_path / "suite.toml"
    path.write_text(SUITE_TOML)
    out = tmp_path / "league"
    res = CliRunner().invoke(cli, ["compare", str(path), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output.strip().splitlines()[-1])
    assert {e["law"] for e in doc["ranking"]} == {"tdc", "pid"}
    saved = json.loads((out / "league.json").read_text())
    assert [p["name"] for p in saved["suite"]["plant"]] == ["mck"]
    assert all(r["tuned"]["at_edge"] == [] for r in saved["results"])
    report = (out / "report.md").read_text()
    assert report.startswith("# The league") and "mean log₁₀ ratio" in report and "ideal sensing" in report
    assert "| its order (1 or 2), b̄ (for its poles) |" in report  # what each law knows, beside its place
    assert "data:image/png;base64" in (out / "report.html").read_text()
    assert (out / "figures" / "pareto-mck.png").stat().st_size > 1000


SUITE_TOML = """
[league]
include_default = false
ts = 1e-3
t_final = 2.0
settle = 0.5

[tuning]
evaluations = 8
t_final = 1.0

[conditions]
draws = 2
noise_seeds = 1

[budget]
plant = ""

[[plant]]
name = "mck"
builtin = "mck-linear"
u_limit = 30.0

[[law]]
name = "tdc"
law = "tdc"
tune = {lam = [1e-3, 0.1], reaching_gain = [1e-3, 0.1], input_gain = [0.3, 3.0], cutoff = [1e-2, 0.3]}

[[law]]
name = "pid"
law = "pid"
design = "poles"
tune = {pole = [1e-3, 0.1], input_gain = [0.3, 3.0], cutoff = [1e-2, 0.3]}
"""


def test_on_a_running_dask_scheduler_the_league_is_the_same(tmp_path: Path) -> None:
    """``--dask ADDRESS``: the pairs run on a scheduler's workers; the same gains and ranking as in one process."""
    from distributed import LocalCluster

    path = tmp_path / "suite.toml"
    path.write_text(SUITE_TOML)
    outs = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:  # fmt: skip
        for where, flags in (("here", ["--jobs", "1"]), ("dask", ["--dask", cluster.scheduler_address])):
            res = CliRunner().invoke(cli, ["compare", str(path), "--out", str(tmp_path / where), *flags, "--json"])
            assert res.exit_code == 0, res.output
            outs.append(json.loads(res.output.strip().splitlines()[-1]))
    assert outs[0]["ranking"] == outs[1]["ranking"] and outs[0]["tuned"] == outs[1]["tuned"]


@pytest.mark.slow
def test_compare_quick_writes_the_default_league(tmp_path: Path) -> None:
    """The default suite, --quick, from the command line: every plant and law family of the shipped league."""
    out = tmp_path / "league"
    res = CliRunner().invoke(cli, ["compare", "--quick", "--out", str(out), "--jobs", "2", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output.strip().splitlines()[-1])
    assert {e["law"] for e in doc["ranking"]} == {"model-free", "tdc", "ipid", "pid", "pid-ff", "computed-torque"}
    saved = json.loads((out / "league.json").read_text())
    assert {p["name"] for p in saved["suite"]["plant"]} >= {"mck-linear", "third-order", "mck-light", "two-link-arm"}
    assert all(math.isfinite(r["tuned"]["cost"]) for r in saved["results"] if "skipped" not in r)
    assert (out / "figures" / "spread-two-link-arm.png").stat().st_size > 1000
    assert saved["compiled"] is False and "in pure Python" in (out / "report.md").read_text()
    assert [b["evaluations"] for b in saved["budgets"]] == [12, 24]
    for r in saved["results"]:  # tight binds in every pair: at the limit, or failing for it
        if "skipped" not in r:
            tight = r["conditions"]["tight"]
            assert tight["failed"] == 1.0 or tight["saturated_median"] > 0.01, (r["plant"], r["law"], tight)


BAD = [
    ('[[law]]\nname = "x"\nlaw = "no-such-law"\ntune = {lam = [1.0, 2.0]}\n', "law[8] (x)"),
    ('[tuning]\nbudget = 3\n', "tuning.budget"),
    ('[[law]]\nname = "pid"\nlaw = "pid"\ndesign = "poles"\ntune = {pole = [-1.0, 2.0]}\n', "law[0].tune.pole[0]"),
    ('[[law]]\nname = "pid"\nlaw = "pid"\ndesign = "poles"\ntune = {pole = [0.1, 0.01]}\n', "law[5] (pid).tune.pole"),
    ('[[law]]\nname = "tdc"\nlaw = "tdc"\ntune = {lam = [0.01, 0.1], input_gain = [0.1, 0.4]}\n',
     "law[3] (tdc).tune.input_gain"),
    ('[[law]]\nname = "tdc"\nlaw = "tdc"\ntune = {lam = [0.01, 0.1], input_gain = [1e-3, 1e3]}\n',
     "law[3] (tdc).tune.input_gain"),
    ('[league]\ninclude_default = false\n[[law]]\nname = "tdc"\nlaw = "tdc"\ntune = {lam = [0.01, 0.1]}\n', "plant"),
    ('[[plant]]\nname = "m"\nbuiltin = "mck-linear"\nu_limit = 5.0\nparams = {mass = 1.0}\n', "plant[7]"),
]


@pytest.mark.parametrize(("suite", "where"), BAD)
def test_a_bad_suite_is_one_line_exit_2_and_nothing_written(tmp_path: Path, suite: str, where: str) -> None:
    path = tmp_path / "suite.toml"
    path.write_text(suite)
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["compare", str(path), "--quick", "--out", str(out)])
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.startswith("mfsmc: error")]
    assert len(lines) == 1 and where in lines[0], res.output
    assert not out.exists()


def test_a_scheduler_that_does_not_answer_is_one_line_exit_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib

    monkeypatch.setattr(importlib.import_module("mfsmc.cli.main"), "DASK_TIMEOUT_S", 1)
    path = tmp_path / "suite.toml"
    path.write_text(SUITE_TOML)
    res = CliRunner().invoke(cli, ["compare", str(path), "--out", str(tmp_path / "o"), "--dask", "tcp://127.0.0.1:9"])
    assert res.exit_code == 2 and "--dask" in res.output, res.output
    assert not (tmp_path / "o").exists()
