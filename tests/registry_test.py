"""Laws as plug-ins: a law defined here, in one class and one registration, runs everywhere.

The law is a PI on the position error with its integral in the law's memory:
a law with a state of its own that is no sliding mode law, so it exercises
what the single and the batched loop must carry, and the metrics a law
without a sliding variable must leave out.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numba
import numpy as np
import pytest
from click.testing import CliRunner

import mfsmc
from mfsmc.cli.main import cli
from mfsmc.controllers import LAWS, LawKind, Layout, SampledLaw, register
from mfsmc.scenarios import parse_scenario
from mfsmc.simulation.batch import simulate_batch
from mfsmc.sweeps import open_sweep, run_sweep
from mfsmc.tables import Table

MEMORY = Layout(("u_prev", "integral", "error"))


@numba.njit(cache=False, error_model="numpy")
def pi_step(p, memory, meas, ref, t, dt):  # type: ignore[no-untyped-def]
    e = meas[0] - ref[0]
    u = -p[0] * e - p[1] * memory[1]
    memory[1] += dt * e  # the integral advanced after the sample
    memory[2] = e
    memory[0] = u
    return u


class PITable(Table):
    law: Literal["test_pi"]
    kp: float
    ki: float = 0.0


@register
class PILaw(SampledLaw):
    """u_k = −kp·e_k − ki·I_k, I_{k+1} = I_k + Ts·e_k."""

    kind = LawKind(name="test_pi", memory=MEMORY, carried=("integral",), terms=("integral", "error"),
                   table=PITable, build=lambda t, order, resolve: PILaw(order, t.kp, t.ki))  # fmt: skip

    def __init__(self, order: int, kp: float, ki: float = 0.0) -> None:
        self.order = order
        self.kp, self.ki = float(kp), float(ki)
        super().__init__()

    def _parameters(self) -> np.ndarray:
        return np.array([self.kp, self.ki])

    @property
    def compiled_step(self) -> Callable[..., float]:
        return pi_step

    def kernel_key(self) -> tuple[object, ...]:
        return ("test_pi", pi_step)


PLANT = mfsmc.mck_linear()
TS = 1e-3


def test_the_law_steps_by_hand() -> None:
    ctrl = PILaw(2, kp=2.0, ki=10.0)
    assert ctrl.step((0.5, 0.0, 0.0), (0.0, 0.0, 0.0), dt=0.1) == -1.0  # −2·0.5 − 10·0
    assert ctrl.terms.integral == pytest.approx(0.05)
    assert ctrl.step((0.5, 0.0, 0.0), (0.0, 0.0, 0.0), dt=0.1) == pytest.approx(-1.5)  # −1 − 10·0.05
    ctrl.reset()
    assert ctrl.terms.integral == 0.0 and ctrl.u == 0.0


def test_it_runs_in_simulate_with_its_terms_and_no_sliding_metrics() -> None:
    r = mfsmc.simulate(PLANT, PILaw(2, 40.0, 20.0), mfsmc.Sine(), 3.0, TS)
    assert set(r.terms) == {"integral", "error"} and not r.sliding
    e = r.x[:, 0] - r.x_d[:, 0]
    np.testing.assert_allclose(r.terms["error"], e, rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.terms["integral"], np.cumsum(e) * TS, rtol=1e-12, atol=1e-15)  # I after sample k
    m = r.metrics
    assert not {"sliding_condition", "sliding_violations", "quasi_sliding_band"} & set(m)  # absent, not faked
    assert m["max_abs_error"][0] == np.abs(e[r.t >= r.settle]).max() and not m["diverged"]
    with pytest.raises(AttributeError, match="no 's'"):
        _ = r.s
    python = mfsmc.simulate(PLANT, PILaw(2, 40.0, 20.0), mfsmc.Sine(), 3.0, TS, compiled=False)
    np.testing.assert_allclose(python.terms["integral"], r.terms["integral"], rtol=1e-12, atol=1e-15)


def test_batched_cells_carry_its_memory_and_equal_single_runs() -> None:
    laws = [PILaw(2, kp, ki) for kp, ki in ((10.0, 0.0), (40.0, 20.0), (80.0, 200.0))]
    batched = simulate_batch([PLANT] * 3, laws, mfsmc.Sine(), 3.0, TS, x0=[None, (0.1, 0.0), None])
    for law, x0, b in zip(laws, [None, (0.1, 0.0), None], batched, strict=True):
        single = mfsmc.simulate(PLANT, law, mfsmc.Sine(), 3.0, TS, x0=x0).metrics
        assert single.keys() == b.keys()
        for key in ("max_abs_error", "error_min", "error_max", "u_max", "samples"):
            assert b[key] == single[key], key
        np.testing.assert_allclose(b["rms_error"], single["rms_error"], rtol=1e-12)
        assert b["u_total_variation"] == pytest.approx(single["u_total_variation"], rel=1e-12)


SCENARIO = """
[plant]
builtin = "mck-linear"
[controller]
law = "test_pi"
kp = 40.0
ki = 20.0
[simulation]
t_final = 3.0
ts = 1e-3
"""


def test_scenario_files_sweeps_and_the_command_line_take_it(tmp_path: Path) -> None:
    case = parse_scenario(tomllib.loads(SCENARIO), "pi.toml")
    assert isinstance(case.controller, PILaw) and case.controller.ki == 20.0
    expected = mfsmc.simulate(PLANT, PILaw(2, 40.0, 20.0), mfsmc.Sine(), 3.0, TS).metrics
    assert case.run().metrics == expected

    (tmp_path / "pi.toml").write_text(SCENARIO)
    done = CliRunner().invoke(cli, ["run", str(tmp_path / "pi.toml"), "--json"])
    assert done.exit_code == 0, done.output
    assert json.loads(done.stdout)["metrics"]["max_abs_error"] == expected["max_abs_error"]

    (tmp_path / "bad.toml").write_text(SCENARIO.replace("ki = 20.0", "ki = 20.0\nkd = 1.0"))
    bad = CliRunner().invoke(cli, ["run", str(tmp_path / "bad.toml")])
    assert bad.exit_code == 2 and "controller.kd: unknown key" in bad.stderr

    (tmp_path / "sweep.toml").write_text('scenario = "pi.toml"\n[axes]\n"controller.kp" = [20.0, 40.0]\n')
    run_sweep(tmp_path / "sweep.toml", tmp_path / "o")
    ds = open_sweep(tmp_path / "o")
    assert float(ds["max_abs_error"].sel(controller__kp=40.0, derivative=0)) == expected["max_abs_error"][0]
    assert "sliding_condition" not in ds and "u_total_variation" in ds  # no sliding metrics for a law without s


@numba.njit(cache=False, error_model="numpy")
def scheduled_step(p, memory, meas, ref, t, dt):  # type: ignore[no-untyped-def]
    k = int(memory[1])
    u = -p[k % p.shape[0]] * (meas[0] - ref[0])  # the gain scheduled on the sample, from a table of any length
    memory[1] = k + 1.0
    memory[0] = u
    return u


class ScheduledGain(SampledLaw):
    """u_k = −g[k mod N]·e_k: a law whose parameter array is as long as its table (not registered)."""

    kind = LawKind(name="test_scheduled_gain", memory=Layout(("u_prev", "k")), carried=("k",), terms=())

    def __init__(self, order: int, gains: np.ndarray) -> None:
        self.order, self.gains = order, np.asarray(gains, dtype=np.float64)
        super().__init__()

    def _parameters(self) -> np.ndarray:
        return self.gains.copy()

    @property
    def compiled_step(self) -> Callable[..., float]:
        return scheduled_step

    def kernel_key(self) -> tuple[object, ...]:
        return ("test_scheduled_gain", scheduled_step)


@pytest.mark.parametrize("sizes", [(3, 200), (200, 3)])
def test_a_law_of_any_parameter_count_runs_compiled_as_in_python(sizes: tuple[int, int]) -> None:
    # the single loop copies small parameter arrays onto its stack and reads large ones in place;
    # two laws of one kind and key but of other sizes, in either order, each get their own loop
    for size in sizes:
        gains = np.linspace(5.0, 50.0, size)
        law = ScheduledGain(2, gains)
        compiled = mfsmc.simulate(PLANT, law, mfsmc.Sine(), 0.5, TS)
        python = mfsmc.simulate(PLANT, law, mfsmc.Sine(), 0.5, TS, compiled=False)
        assert compiled.info["compiled"] and np.array_equal(compiled.u, python.u) and np.array_equal(compiled.x, python.x)
        e = compiled.x[:, 0] - compiled.x_d[:, 0]
        k = np.arange(e.size)
        np.testing.assert_array_equal(compiled.u, -gains[k % size] * e)  # the law by hand, sample by sample


def test_the_registry_lists_the_shipped_laws_and_this_one() -> None:
    assert {"model_free", "slotine", "constant", "test_pi"} <= set(LAWS)
    assert LAWS["model_free"].sliding and not LAWS["test_pi"].sliding
    assert LAWS.law_class("test_pi") is PILaw
    with pytest.raises(ValueError, match="slot 0 must be 'u_prev'"):
        LawKind(name="broken", memory=Layout(("integral",)), carried=(), terms=())


def test_parameters_cannot_go_stale() -> None:
    ctrl = mfsmc.ModelFreeSMC(2, lam=20.0, eta=0.1)
    with pytest.raises(AttributeError, match=r"immutable .* ctrl.replace\(K=\.\.\.\)"):
        ctrl.K = 5.0
    assert ctrl.K == 0.1 and "K=0.1" in repr(ctrl)
    stronger = ctrl.replace(K=5.0)
    assert stronger.K == 5.0 and stronger.parameters[mfsmc.controllers.law.P_K] == 5.0 and ctrl.K == 0.1
    r1 = mfsmc.simulate(PLANT, ctrl, mfsmc.Sine(), 1.0, 1e-4)
    r5 = mfsmc.simulate(PLANT, stronger, mfsmc.Sine(), 1.0, 1e-4)
    assert r5.metrics["u_total_variation"] > 10 * r1.metrics["u_total_variation"]  # the change reached the law
    with pytest.raises(ValueError, match="K must be >= eta"):
        ctrl.replace(K=0.01)
    with pytest.raises(ValueError, match=r"has no parameter\(s\) \['gamma'\]"):
        ctrl.replace(gamma=1.0)
    pi = PILaw(2, 1.0)
    with pytest.raises(AttributeError):
        pi.kp = 3.0
    assert pi.replace(ki=2.0).ki == 2.0


LAW_MODULE = '''
from typing import Literal
import numba
import numpy as np
from mfsmc.controllers import LawKind, Layout, SampledLaw, register
from mfsmc.tables import Table


@numba.njit
def gain_step(p, memory, meas, ref, t, dt):
    u = -p[0] * (meas[0] - ref[0])
    memory[0] = u
    return u


class GainTable(Table):
    law: Literal["p_only"]
    kp: float


@register
class POnly(SampledLaw):
    kind = LawKind(name="p_only", memory=Layout(("u_prev",)), carried=(), terms=(), table=GainTable,
                   build=lambda t, order, resolve: POnly(order, t.kp))

    def __init__(self, order, kp):
        self.order = order
        self.kp = kp
        super().__init__()

    def _parameters(self):
        return np.array([self.kp])

    @property
    def compiled_step(self):
        return gain_step

    def kernel_key(self):
        return ("p_only", gain_step)
'''


def test_the_command_line_finds_a_law_by_its_module(tmp_path: Path) -> None:
    (tmp_path / "my_laws.py").write_text(LAW_MODULE)
    (tmp_path / "p.toml").write_text(SCENARIO.replace('law = "test_pi"\nkp = 40.0\nki = 20.0', 'law = "my_laws:POnly"\nkp = 30.0'))
    done = subprocess.run([sys.executable, "-m", "mfsmc", "run", "p.toml", "--json"], cwd=tmp_path, capture_output=True,
                          text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["metrics"]["diverged"] is False
    (tmp_path / "q.toml").write_text(SCENARIO.replace('law = "test_pi"', 'law = "my_laws:GainTable"'))
    bad = subprocess.run([sys.executable, "-m", "mfsmc", "run", "q.toml"], cwd=tmp_path, capture_output=True, text=True)
    assert bad.returncode == 2 and "controller.law: 'my_laws:GainTable' is not an mfsmc law" in bad.stderr


def test_an_installed_packages_entry_point_registers_its_law(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import importlib.metadata

    (tmp_path / "plugin_laws.py").write_text(LAW_MODULE.replace('"p_only"', '"p_plugin"'))
    monkeypatch.syspath_prepend(str(tmp_path))
    point = importlib.metadata.EntryPoint(name="p_plugin", value="plugin_laws:POnly", group="mfsmc.laws")
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group: [point] if group == "mfsmc.laws" else [])
    case = parse_scenario(tomllib.loads(SCENARIO.replace('law = "test_pi"\nkp = 40.0\nki = 20.0', 'law = "p_plugin"\nkp = 30.0')))
    assert case.controller.kind.name == "p_plugin" and "p_plugin" in LAWS
