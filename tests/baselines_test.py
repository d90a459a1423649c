"""The laws a user would pick instead: TDC, the intelligent PID and a PID, by hand, by identity, against simple-pid."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from simple_pid import PID as SimplePID

import mfsmc
from mfsmc.scenarios import parse_scenario
from mfsmc.simulation.batch import simulate_batch

PLANT = mfsmc.mck_linear()


def test_tdc_is_the_model_free_law_without_its_switching_term() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        lam, ks, bbar = rng.uniform(1, 40), rng.uniform(0, 10), rng.uniform(0.2, 3)
        meas, ref = rng.normal(size=3), rng.normal(size=3)
        tdc = mfsmc.TDC(2, lam, reaching_gain=ks, input_gain=bbar)
        smc = mfsmc.ModelFreeSMC(2, lam, 0.1, K=0.7, reaching_gain=ks, input_gain=bbar)
        u_tdc, u_smc = tdc.step(meas, ref), smc.step(meas, ref)
        assert u_tdc - u_smc == pytest.approx(smc.terms.w / bbar, rel=1e-12, abs=1e-12)  # u_smc = u_tdc − w/b̄
        assert tdc.terms.s == smc.terms.s and tdc.terms.sdot == smc.terms.sdot


def test_ipid_with_these_gains_is_tdc_over_a_run() -> None:
    lam, ks, bbar = 20.0, 5.0, 1.0
    tdc = mfsmc.simulate(PLANT, mfsmc.TDC(2, lam, ks, bbar), mfsmc.Sine(), 3.0, 1e-4, x0=(0.05, 0.0))
    ipid = mfsmc.simulate(PLANT, mfsmc.IntelligentPID(2, alpha=bbar, kp=lam * ks, ki=0.0, kd=lam + ks),
                          mfsmc.Sine(), 3.0, 1e-4, x0=(0.05, 0.0))  # fmt: skip
    np.testing.assert_allclose(ipid.u, tdc.u, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ipid.x, tdc.x, rtol=1e-12, atol=1e-12)


def test_ipid_second_order_step_by_hand() -> None:
    ctrl = mfsmc.IntelligentPID(2, alpha=0.5, kp=4.0, ki=2.0, kd=3.0)
    # F̂ = 1.0 − 0.5·0 = 1; u = (−1 + 0.2 − 4·0.1 − 2·0 − 3·(0.3 − 0.1))/0.5 = −3.6
    assert ctrl.step((0.1, 0.3, 1.0), (0.0, 0.1, 0.2), dt=0.01) == pytest.approx(-3.6)
    assert ctrl.terms.integral == pytest.approx(0.001) and ctrl.terms.F_hat == pytest.approx(1.0)
    # next: F̂ = 1.0 − 0.5·(−3.6) = 2.8; u = (−2.8 + 0.2 − 0.4 − 2·0.001 − 0.6)/0.5
    assert ctrl.step((0.1, 0.3, 1.0), (0.0, 0.1, 0.2), dt=0.01) == pytest.approx((-2.8 + 0.2 - 0.4 - 0.002 - 0.6) / 0.5)


@pytest.mark.parametrize("limits", [None, (-1.5, 2.0)])
def test_pid_equals_simple_pid_sample_by_sample(limits: tuple[float, float] | None) -> None:
    rng = np.random.default_rng(3)
    ours = mfsmc.PID(kp=3.0, ki=20.0, kd=0.05, output_limits=limits, derivative="difference")
    theirs = SimplePID(3.0, 20.0, 0.05, setpoint=0.0, sample_time=None, output_limits=limits or (None, None))
    dt = 1e-3
    x = np.cumsum(rng.normal(scale=0.05, size=2000))
    xd = np.sin(np.arange(2000) * dt * 3.0)
    for xk, xdk in zip(x, xd, strict=True):
        theirs.setpoint = xdk
        expected = theirs(xk, dt=dt)
        assert ours.step((xk, 0.0, 0.0), (xdk, 0.0, 0.0), dt=dt) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_pid_measured_derivative_and_filter() -> None:
    pid = mfsmc.PID(kp=0.0, kd=2.0)
    assert pid.step((0.0, 0.5, 0.0), (0.0, 0.1, 0.0)) == pytest.approx(-0.8)  # kd·(ẋ_d − ẋ)
    filtered = mfsmc.PID(kp=0.0, kd=1.0, derivative_filter=10.0)
    first = filtered.step((0.0, 1.0, 0.0), (0.0, 0.0, 0.0), dt=0.01)
    second = filtered.step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), dt=0.01)
    a = 0.01 / (0.01 + 1 / (2 * np.pi * 10.0))
    assert first == -1.0 and second == pytest.approx(-1.0 + a * (0.0 + 1.0))


LAWS = [
    pytest.param(mfsmc.TDC(2, 20.0, 5.0), marks=pytest.mark.slow, id="TDC"),  # the default suite: the filtered PID
    pytest.param(mfsmc.IntelligentPID(2, alpha=1.0, kp=100.0, ki=50.0, kd=25.0), marks=pytest.mark.slow, id="IntelligentPID"),
    pytest.param(mfsmc.PID(kp=60.0, ki=30.0, kd=12.0, output_limits=(-20.0, 20.0)), marks=pytest.mark.slow, id="PID0"),
    pytest.param(mfsmc.PID(kp=60.0, ki=30.0, kd=12.0, derivative="difference", derivative_filter=50.0), id="PID1"),
]


@pytest.mark.parametrize("law", LAWS)
def test_each_law_batched_equals_its_single_run(law: mfsmc.SampledLaw) -> None:
    laws = [law, law.replace()]  # two cells of the law, on two plants
    plants = [PLANT, mfsmc.mck_linear(m=2.5)]
    batched = simulate_batch(plants, laws, mfsmc.Sine(), 2.0, 1e-3)
    for plant, ctrl, b in zip(plants, laws, batched, strict=True):
        single = mfsmc.simulate(plant, ctrl, mfsmc.Sine(), 2.0, 1e-3).metrics
        assert single.keys() == b.keys() and "sliding_condition" not in b
        assert b["max_abs_error"] == single["max_abs_error"] and b["u_max"] == single["u_max"]
        np.testing.assert_allclose(b["rms_error"], single["rms_error"], rtol=1e-12)


@pytest.mark.parametrize(("table", "kind"), [
    ('law = "tdc"\nlam = 20.0\nreaching_gain = 5.0', mfsmc.TDC),
    ('law = "ipid"\nalpha = 1.0\nkp = 100.0\nkd = 25.0', mfsmc.IntelligentPID),
    ('law = "pid"\nkp = 60.0\nki = 30.0\nkd = 12.0\noutput_limits = [-20.0, 20.0]', mfsmc.PID),
])  # fmt: skip
def test_scenario_files_name_each_law(table: str, kind: type) -> None:
    case = parse_scenario(tomllib.loads(f'[plant]\nbuiltin = "mck-linear"\n[controller]\n{table}\n'
                                        "[simulation]\nt_final = 2.0\nts = 1e-3\n"))  # fmt: skip
    assert isinstance(case.controller, kind)
    assert case.run().metrics["max_abs_error"][0] < 0.05


@pytest.mark.parametrize(("make", "match"), [
    (lambda: mfsmc.PID(kp=-1.0), "kp must be >= 0"),
    (lambda: mfsmc.IntelligentPID(2, alpha=0.0, kp=1.0), "alpha must be non-zero"),
    (lambda: mfsmc.IntelligentPID(3, alpha=1.0, kp=1.0), "order must be 1 or 2"),
    (lambda: mfsmc.PID(kp=1.0, derivative="central"), "derivative must be 'measured' or 'difference'"),
    (lambda: mfsmc.TDC(2, lam=-1.0), "lam must be > 0"),
])  # fmt: skip
def test_bad_gains_are_refused(make, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=match):
        make()


def _mck_f(t: float, x: np.ndarray) -> float:
    return -(0.8 * x[1] + 2.0 * x[0]) / 2.0


def _mck_g(t: float, x: np.ndarray) -> float:
    return 0.5


def test_computed_torque_with_the_exact_model_gives_the_designed_error_dynamics() -> None:
    lam, e0 = 10.0, 0.05
    r = mfsmc.simulate(PLANT, mfsmc.ComputedTorque(2, _mck_f, _mck_g, lam), mfsmc.Sine(), 2.0, 1e-4, x0=(e0, 1.5707963267948966))
    t = r.t
    designed = e0 * (1 + lam * t) * np.exp(-lam * t)  # (d/dt + λ)² e = 0 with e(0) = e0, ė(0) = 0
    np.testing.assert_allclose(r.error[:, 0], designed, atol=2e-3 * e0)  # the held input costs O(Ts)
    wrong = mfsmc.simulate(PLANT, mfsmc.ComputedTorque(2, _mck_f, lambda t, x: 0.35, lam), mfsmc.Sine(), 2.0, 1e-4)
    exact = mfsmc.simulate(PLANT, mfsmc.ComputedTorque(2, _mck_f, _mck_g, lam), mfsmc.Sine(), 2.0, 1e-4)
    assert wrong.metrics["max_abs_error"][0] > 100 * exact.metrics["max_abs_error"][0]  # a 30 % wrong ĝ costs


def test_computed_torque_in_a_scenario_file(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "mck_model.py").write_text("def f(t, x):\n    return -(0.8 * x[1] + 2.0 * x[0]) / 2.0\n\n"
                                           "def g(t, x):\n    return 0.5\n")  # fmt: skip
    monkeypatch.chdir(tmp_path)
    case = parse_scenario(tomllib.loads('[plant]\nbuiltin = "mck-linear"\n[controller]\nlaw = "computed_torque"\n'
                                        'fhat = "mck_model:f"\nghat = "mck_model:g"\nlam = 10.0\n'
                                        "[simulation]\nt_final = 2.0\nts = 1e-4\n"))  # fmt: skip
    assert isinstance(case.controller, mfsmc.ComputedTorque)
    assert set(case.functions()) == {"controller.fhat", "controller.ghat"}  # they key a sweep's checkpoints
    assert case.run().metrics["max_abs_error"][0] < 1e-5


def test_super_twisting_steps_by_hand() -> None:
    ctrl = mfsmc.ModelFreeSMC(2, 20.0, 0.1, switching="super_twisting", k1=0.5, k2=2.0)
    # s = λ·x̃ = 0.2, ṡ = 0: w = 0.5·√0.2 + v(= 0), v ← 0 + 1e-3·2·sgn(0.2)
    assert ctrl.step((0.01, 0.0, 0.0), (0.0, 0.0, 0.0), dt=1e-3) == pytest.approx(-0.5 * 0.2**0.5)
    assert ctrl.terms.v == pytest.approx(2e-3)
    # then u = u_prev − (0 + 0.5·√0.2 + 0.002)
    assert ctrl.step((0.01, 0.0, 0.0), (0.0, 0.0, 0.0), dt=1e-3) == pytest.approx(-2 * 0.5 * 0.2**0.5 - 2e-3)


def test_super_twisting_tracks_without_chattering_batched_as_single() -> None:
    laws = [mfsmc.ModelFreeSMC(2, 20.0, 0.1, switching="super_twisting", k1=k1, k2=k2) for k1, k2 in ((0.5, 2.0), (1.0, 8.0))]
    sign = mfsmc.simulate(PLANT, mfsmc.ModelFreeSMC(2, 20.0, 0.1), mfsmc.Sine(), 3.0, 1e-4).metrics
    batched = simulate_batch([PLANT] * 2, laws, mfsmc.Sine(), 3.0, 1e-4)
    for law, b in zip(laws, batched, strict=True):
        single = mfsmc.simulate(PLANT, law, mfsmc.Sine(), 3.0, 1e-4).metrics
        assert b["max_abs_error"] == single["max_abs_error"] and b["sliding_condition"] == single["sliding_condition"]
        assert single["quasi_sliding_band"] == pytest.approx(2 * law.switching.k1 * 1e-4)
        assert single["u_total_variation"] < sign["u_total_variation"] / 50  # continuous w: no chattering
        assert single["max_abs_error"][0] < sign["max_abs_error"][0]


def test_super_twisting_needs_its_gains() -> None:
    with pytest.raises(ValueError, match="k1 and k2 are required"):
        mfsmc.ModelFreeSMC(2, 20.0, 0.1, switching="super_twisting")
    with pytest.raises(ValueError, match="k1 and k2 apply to switching='super_twisting' only"):
        mfsmc.ModelFreeSMC(2, 20.0, 0.1, k1=1.0)
    case = parse_scenario(tomllib.loads('[plant]\nbuiltin = "mck-linear"\n[controller]\nlam = 20.0\neta = 0.1\n'
                                        'switching = "super_twisting"\nk1 = 0.5\nk2 = 2.0\n'
                                        "[simulation]\nt_final = 1.0\nts = 1e-4\n"))  # fmt: skip
    assert case.controller.switching.k2 == 2.0
