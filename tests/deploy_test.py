"""The C export: every exportable law, compiled with strict warnings, agrees sample by sample with the Python law."""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mfsmc import (
    PID,
    TDC,
    ConstantInput,
    IntelligentPID,
    ModelFreeSMC,
    PerChannel,
    Plant,
    Sine,
    builtin_plant,
    export_c,
    mck_linear,
    simulate,
    slotine_li_example,
    two_link_arm,
)
from mfsmc.cli.main import cli
from mfsmc.deploy import c_code

GCC = shutil.which("gcc")
pytestmark = pytest.mark.skipif(GCC is None, reason="needs gcc to compile the exported C")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
DOCS = Path(__file__).resolve().parents[1] / "docs" / "deploy.md"


def arm_bbar() -> np.ndarray:
    return two_link_arm().B(0.0, np.array([0.0, 0.0, math.pi / 2, 0.0]))


# (plant, law, references): each law on a plant it can track, so the run exercises its branches.
CASES = {
    "model_free-sign-limits": lambda: (mck_linear(), ModelFreeSMC(2, 20.0, 0.1, K=0.5, input_gain=0.4, u_limits=(-1.5, 1.5)), Sine()),
    "model_free-sat": lambda: (mck_linear(), ModelFreeSMC(2, 20.0, 0.1, switching="sat", phi=0.02, input_gain=0.5), Sine()),
    "model_free-boundary_layer-order3": lambda: (builtin_plant("third-order"), ModelFreeSMC(3, 10.0, 0.1, K=0.3, reaching_gain=5.0,
                                                 switching="boundary_layer"), Sine()),  # fmt: skip
    "model_free-super_twisting": lambda: (mck_linear(), ModelFreeSMC(2, 20.0, 0.1, switching="super_twisting", k1=0.5, k2=2.0,
                                                             input_gain=0.5), Sine()),  # fmt: skip
    "tdc": lambda: (mck_linear(), TDC(2, 20.0, reaching_gain=10.0, input_gain=0.6), Sine()),
    "pid-difference-filter": lambda: (mck_linear(), PID(40.0, 20.0, 8.0, output_limits=(-4.0, 4.0), derivative="difference",
                                                 derivative_filter=30.0), Sine()),  # fmt: skip
    "pid-measured": lambda: (mck_linear(), PID(40.0, 5.0, 8.0), Sine()),
    "pid-feedforward": lambda: (mck_linear(), PID(40.0, 5.0, 8.0, feedforward=0.8), Sine()),
    "ipid-order2": lambda: (mck_linear(), IntelligentPID(2, 0.5, 100.0, 10.0, 20.0, u_limits=(-3.0, 3.0)), Sine()),
    "ipid-order1": lambda: (Plant(1, lambda t, x: -x[0], gain=2.0), IntelligentPID(1, 2.0, 20.0, 5.0), Sine()),
    "constant": lambda: (mck_linear(), ConstantInput(2, 0.75), Sine()),
    "arm-model_free": lambda: (two_link_arm(), ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=[0.2, 0.3],
                                                           switching=["sign", "boundary_layer"], input_gain=arm_bbar(),
                                                           u_limits=(-40.0, 40.0)),  # fmt: skip
                               [Sine(0.5), Sine(0.5, offset=math.pi / 2)]),
    "arm-per_channel_pid": lambda: (two_link_arm(), PerChannel([PID(200.0, 50.0, 30.0), PID(100.0, 20.0, 15.0, order=2)]),
                                    [Sine(0.3), Sine(0.3, offset=math.pi / 2)]),  # fmt: skip
}
CONTINUOUS = ("model_free-boundary_layer-order3", "tdc", "pid-measured", "ipid-order2", "constant")


def replay(plant, law, ref, t_final=0.6, ts=1e-3):  # type: ignore[no-untyped-def]
    """A run (the loop's pure-Python twin: no compiling), and the measurement and reference the law read at
    each sample (x … x^(n) per channel)."""
    result = simulate(plant, law, ref, t_final, ts, compiled=False)
    assert not result.diverged
    u = result.u.reshape(len(result.t), -1)
    orders = law.order if isinstance(law.order, tuple) else (law.order,)
    meas, refs = [], []
    u_prev = np.zeros(u.shape[1])
    for k, t in enumerate(result.t):
        row = np.atleast_2d(result.x)[k] if result.x.ndim > 1 else result.x[k : k + 1]
        state = np.concatenate([row[o : o + n] for o, n in zip(np.cumsum((0,) + tuple(n + 1 for n in orders)), orders)])
        highest = np.atleast_1d(plant.derivative(t, state, u_prev if u.shape[1] > 1 else u_prev[0]))
        m = []
        for i, (o, n) in enumerate(zip(np.cumsum((0,) + tuple(n + 1 for n in orders)), orders)):
            m += list(row[o : o + n]) + [highest[i]]
        meas.append(m)
        refs.append(list(np.atleast_2d(result.x_d)[k]))
        u_prev = u[k]
    return result, np.array(meas), np.array(refs), u, ts


def build(law, tmp: Path, ts: float, real: str = "double", name: str = "ctrl", extra=()):  # type: ignore[no-untyped-def]
    """Export, compile with the strict flags into a shared library, and load it."""
    export_c(law, tmp / "src", ts, name=name, real=real)
    lib = tmp / f"lib{name}.so"
    subprocess.run([GCC, *STRICT, *extra, "-O2", "-shared", "-fPIC", str(tmp / "src" / f"{name}.c"), "-o", str(lib), "-lm"],
                   check=True, capture_output=True, text=True)  # fmt: skip
    return ctypes.CDLL(str(lib))


def run_c(lib, name: str, law, meas: np.ndarray, refs: np.ndarray, real: str = "double", memory=None) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Step the compiled law through the recorded samples; the inputs it writes.

    With ``memory`` (a function of k), the law's memory is set to it before
    sample k: each step then starts where the Python law's did.
    """
    c_real = ctypes.c_double if real == "double" else ctypes.c_float
    np_real = np.float64 if real == "double" else np.float32
    size = law.initial_state().size

    class State(ctypes.Structure):
        _fields_ = [("memory", c_real * size), ("k", ctypes.c_ulong)]

    state = State()
    m = law.channels if hasattr(law, "channels") else 1
    getattr(lib, f"{name}_init")(ctypes.byref(state))
    step = getattr(lib, f"{name}_step")
    out = np.zeros((len(meas), m), dtype=np_real)
    u = (c_real * m)()
    for k in range(len(meas)):
        if memory is not None:
            state.memory[:] = [float(v) for v in memory(k)]
        mk = np.ascontiguousarray(meas[k], dtype=np_real)
        rk = np.ascontiguousarray(refs[k], dtype=np_real)
        step(ctypes.byref(state), mk.ctypes.data_as(ctypes.POINTER(c_real)), rk.ctypes.data_as(ctypes.POINTER(c_real)), u)
        out[k] = list(u)
    assert state.k == len(meas)
    return out.astype(np.float64)


@pytest.mark.parametrize("case", list(CASES))
def test_c_law_equals_python_law_sample_by_sample(case: str, tmp_path: Path) -> None:
    plant, law, ref = CASES[case]()
    result, meas, refs, u_sim, ts = replay(plant, law, ref)
    python = law.replace()  # a fresh copy, stepped in Python through the same samples
    u_py = np.array([np.atleast_1d(python.step(meas[k], refs[k], t=k * ts, dt=ts)) for k in range(len(meas))])
    np.testing.assert_allclose(u_py, u_sim, rtol=0, atol=1e-12)  # the samples are the ones the loop's law read
    u_c = run_c(build(law, tmp_path, ts), "ctrl", law, meas, refs)
    assert np.ptp(u_c, axis=0).max() > 0 or case == "constant"  # the run moves the input: the check means something
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", list(CASES))
def test_float_build_is_single_precision_throughout(case: str, tmp_path: Path) -> None:
    """No float is promoted to double anywhere (-Wdouble-promotion); a smooth law's step, started from the
    Python law's memory, agrees with it to float rounding.

    (The law integrates its input, u_k = u_{k-1} + …, so a float law replayed open loop drifts from the
    double one by its rounding, summed; in a loop the feedback takes that out. A switching law's sgn(s)
    flips at other samples in float: compiled strictly is what it is held to.)
    """
    plant, law, ref = CASES[case]()
    lib = build(law, tmp_path, 1e-3, real="float", extra=("-Wdouble-promotion",))
    if case not in CONTINUOUS:
        return
    _, meas, refs, _, ts = replay(plant, law, ref)
    meas, refs = (a.astype(np.float32).astype(np.float64) for a in (meas, refs))  # the values the float law is given
    python, u_py, before = law.replace(), [], []
    for k in range(len(meas)):
        before.append(np.float32([python.terms[n] for n in law.kind.memory.names]))
        python._state[:] = before[k]  # the double law starts each sample from the float law's memory
        u_py.append(python.step(meas[k], refs[k], t=k * ts, dt=ts))
    u_c = run_c(lib, "ctrl", law, meas, refs, real="float", memory=lambda k: before[k])
    scale = np.abs(u_py).max()
    np.testing.assert_allclose(u_c[:, 0], u_py, rtol=0, atol=1e-6 * scale)
    assert np.abs(u_c[:, 0] - u_py).max() > 0 or case == "constant"  # it is single precision, not double


def test_the_applied_input_set_in_c_is_the_one_set_in_python(tmp_path: Path) -> None:
    """NAME_set_applied, as SampledLaw.set_applied: the u_{k-1} of the next step, one channel and many."""
    for law, meas, ref, applied in [
        (ModelFreeSMC(2, 20.0, 0.1, input_gain=0.5), [0.1, 0.0, 0.2], [0.0] * 3, [0.7]),
        (ModelFreeSMC(order=(2, 1), lam=10.0, eta=0.1, input_gain=[[2.0, 1.0], [0.0, 1.0]]), [0.1, 0.0, 0.2, 0.0, 0.3],
         [0.0] * 5, [0.7, -0.4]),
    ]:  # fmt: skip
        lib = build(law, tmp_path / str(len(applied)), 1e-3)
        python = law.replace()
        python.step(meas, ref, dt=1e-3)
        python.set_applied(applied if len(applied) > 1 else applied[0])
        expected = np.atleast_1d(python.step(meas, ref, dt=1e-3))
        c_real = ctypes.c_double

        class State(ctypes.Structure):
            _fields_ = [("memory", c_real * law.initial_state().size), ("k", ctypes.c_ulong)]

        state, u = State(), (c_real * len(applied))()
        m, r = (c_real * len(meas))(*meas), (c_real * len(ref))(*ref)
        lib.ctrl_init(ctypes.byref(state))
        lib.ctrl_step(ctypes.byref(state), m, r, u)
        lib.ctrl_set_applied(ctypes.byref(state), (c_real * len(applied))(*applied))
        lib.ctrl_step(ctypes.byref(state), m, r, u)
        np.testing.assert_allclose(list(u), expected, rtol=0, atol=1e-15)


def _object(law, tmp: Path, real: str, flags=()) -> Path:  # type: ignore[no-untyped-def]
    export_c(law, tmp / real, 1e-3, name="ctrl", real=real)
    obj = tmp / real / "ctrl.o"
    subprocess.run([GCC, *STRICT, *flags, "-c", str(tmp / real / "ctrl.c"), "-o", str(obj)], check=True, capture_output=True)
    return obj


def _symbols(obj: Path, *options: str) -> list[tuple[str, str]]:
    """(type, name) of each symbol nm lists for ``obj``."""
    out = subprocess.run(["nm", *options, str(obj)], check=True, capture_output=True, text=True).stdout
    return [(line.split()[-2], line.split()[-1]) for line in out.splitlines() if line.strip()]


NM = shutil.which("nm")


@pytest.mark.skipif(NM is None, reason="needs nm (binutils) to list the object's symbols")
@pytest.mark.parametrize("case", list(CASES))
def test_the_step_calls_no_libm_function_but_sqrt_and_fabs(case: str, tmp_path: Path) -> None:
    """Compiled with -fno-builtin, so that every call stays a call: what the object needs from outside is at most
    sqrt and fabs (their float forms in a float build); the boundary layer's exp is a constant of the file."""
    _, law, _ = CASES[case]()
    for real, allowed in (("double", {"sqrt", "fabs"}), ("float", {"sqrtf", "fabsf"})):
        needed = {name for kind, name in _symbols(_object(law, tmp_path, real, ("-O2", "-fno-builtin")), "-u")}
        assert needed <= allowed, f"{case} ({real}) calls {sorted(needed - allowed)}"
        if "super_twisting" in case:
            assert {"sqrt", "sqrtf"} & needed  # the check sees calls: super-twisting's sqrt|s| is one


@pytest.mark.skipif(NM is None, reason="needs nm (binutils) to list the object's symbols")
@pytest.mark.parametrize("case", ["model_free-boundary_layer-order3", "arm-model_free", "arm-per_channel_pid"])
def test_the_files_hold_no_mutable_global(case: str, tmp_path: Path) -> None:
    """Every datum of the object is read-only (nm's r/R) or the caller's: instances in separate structs share nothing."""
    _, law, _ = CASES[case]()
    symbols = _symbols(_object(law, tmp_path, "double", ("-O0",)))
    writable = [(kind, name) for kind, name in symbols if kind in "BbDdCGgSsVv"]
    assert not writable, writable
    assert any(kind in "rR" for kind, _ in symbols)  # the constant tables are there, read-only (-O0 keeps them)


def test_no_loop_of_the_step_depends_on_the_data() -> None:
    """Every loop of every exported law runs to a bound fixed by the files (the channels, an order, a length):
    no while, no goto, no for whose bound is a value the step computes."""
    bounds = re.compile(r"^(n|MFSMC_M|M_SIZE|\d+|[A-Z_]+_LENGTH)$")
    for case, make in CASES.items():
        _, law, _ = make()
        _, body = c_code(law, 1e-3)
        assert not re.search(r"\b(while|goto)\b", body), case
        loops = re.findall(r"for \((\w+) = [^;]+; \1 < ([^;]+);", body)
        assert loops and len(loops) == body.count("for ("), case
        assert all(bounds.match(bound.strip()) for _, bound in loops), (case, loops)
    assert "int n = (int)p[P_order]" in c_code(IntelligentPID(2, 0.5, 100.0, 10.0, 20.0), 1e-3)[1]  # n: a constant


@pytest.mark.parametrize("real", ["double", "float"])
def test_a_non_finite_input_holds_the_last_input_and_says_so(real: str, tmp_path: Path) -> None:
    """A NaN or an infinite value in meas or ref: the step returns NAME_HELD with the last u and leaves the law's memory as
    it was; the next finite sample is the Python law's step as if the held ones had not come."""
    law = ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=[0.2, 0.3], switching=["sign", "boundary_layer"],
                       input_gain=arm_bbar(), u_limits=(-40.0, 40.0))  # fmt: skip
    lib = build(law, tmp_path, 1e-3, real=real)
    c_real, np_real = (ctypes.c_double, np.float64) if real == "double" else (ctypes.c_float, np.float32)

    class State(ctypes.Structure):
        _fields_ = [("memory", c_real * law.initial_state().size), ("k", ctypes.c_ulong)]

    state, u = State(), (c_real * 2)()
    lib.ctrl_init(ctypes.byref(state))
    rng = np.random.default_rng(7)
    good = [np_real(rng.normal(size=6)) for _ in range(3)]
    zero = np.zeros(6, dtype=np_real)
    bad = [np.where(np.arange(6) == i, v, zero).astype(np_real) for i, v in ((2, np.nan), (5, np.inf), (0, -np.inf))]

    def step(meas, ref):  # type: ignore[no-untyped-def]
        m, r = (c_real * 6)(*map(float, meas)), (c_real * 6)(*map(float, ref))
        return lib.ctrl_step(ctypes.byref(state), m, r, u), np.array(list(u))

    python = law.replace()
    status, first = step(good[0], zero)
    assert status == 0 and np.abs(first).max() > 0
    python.step(good[0].astype(float), zero.astype(float), dt=1e-3)
    memory = list(state.memory)
    for meas, ref in [(bad[0], zero), (good[1], bad[1]), (bad[2], bad[2])]:
        status, held = step(meas, ref)
        assert status == 1 and list(state.memory) == memory  # HELD, nothing of the law moved
        np.testing.assert_array_equal(held, first)
    assert state.k == 4
    status, after = step(good[1], zero)
    expected = np.atleast_1d(python.step(good[1].astype(float), zero.astype(float), dt=1e-3))
    assert status == 0
    np.testing.assert_allclose(after, expected, rtol=0, atol=1e-12 if real == "double" else 1e-4 * np.abs(expected).max())
    assert "#define CTRL_HELD 1" in (tmp_path / "src" / "ctrl.h").read_text()


def test_two_controllers_link_into_one_program(tmp_path: Path) -> None:
    """Names keep two exported laws apart: one double, one float, in one program, each as in Python."""
    export_c(ModelFreeSMC(2, 20.0, 0.1, input_gain=0.5), tmp_path / "a", 1e-3, name="pitch")
    export_c(PID(2.0, 1.0, 0.5), tmp_path / "b", 1e-3, name="roll", real="float")
    main = tmp_path / "main.c"
    main.write_text("""#include <stdio.h>
#include "pitch.h"
#include "roll.h"
int main(void)
{
    pitch_t p; roll_t r;
    double mp[3] = {0.1, 0.0, 0.2}, rp[3] = {0.0, 0.0, 0.0}, up[1];
    float mr[3] = {0.1f, 0.0f, 0.0f}, rr[3] = {0.0f, 0.0f, 0.0f}, ur[1];
    pitch_init(&p); roll_init(&r);
    pitch_step(&p, mp, rp, up); roll_step(&r, mr, rr, ur);
    printf("%.17g %.9g\\n", up[0], (double)ur[0]);
    return 0;
}
""")
    exe = tmp_path / "main"
    subprocess.run([GCC, *STRICT, "-I", str(tmp_path / "a"), "-I", str(tmp_path / "b"), str(main), str(tmp_path / "a" / "pitch.c"),
                    str(tmp_path / "b" / "roll.c"), "-o", str(exe), "-lm"], check=True, capture_output=True, text=True)  # fmt: skip
    up, ur = map(float, subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split())
    assert up == ModelFreeSMC(2, 20.0, 0.1, input_gain=0.5).step((0.1, 0.0, 0.2), (0.0, 0.0, 0.0))  # −(0.2 + 20·0 + …)/0.5
    assert up == pytest.approx(-(0.2 + 0.1) / 0.5, abs=1e-15)  # ṡ = ẍ + λẋ = 0.2, w = K·sgn(λx) = 0.1
    assert ur == pytest.approx(PID(2.0, 1.0, 0.5).step((0.1, 0.0, 0.0), (0.0, 0.0, 0.0), dt=1e-3), rel=1e-6)


def test_generated_files_name_their_source_and_constants(tmp_path: Path) -> None:
    header, body = c_code(TDC(2, 20.0, input_gain=0.5), 1e-4, name="axis", source="pitch.toml")
    assert "generated by mfsmc" in header and "from pitch.toml" in body
    assert "#define AXIS_TS 0.0001" in header and "int axis_step(axis_t *c, const axis_real_t *meas" in header
    assert re.search(r"2\.0 /\* \[5\] inv_bbar \*/", body)  # 1/b̄, named by its slot
    assert "malloc" not in body and "static mfsmc_real_t" not in body.replace("static inline mfsmc_real_t", "")


def test_docs_example_main_compiles_and_runs(tmp_path: Path) -> None:
    """docs/deploy.md's main.c, against the controller its TOML exports, prints what the Python law computes."""
    text = DOCS.read_text(encoding="utf-8")
    scenario = re.search(r"```toml\n(.*?)```", text, flags=re.S).group(1)  # type: ignore[union-attr]
    main = re.search(r"```c\n(.*?)```", text, flags=re.S).group(1)  # type: ignore[union-attr]
    (tmp_path / "pitch.toml").write_text(scenario)
    done = CliRunner().invoke(cli, ["export-c", str(tmp_path / "pitch.toml"), "--out", str(tmp_path / "out")])
    assert done.exit_code == 0, done.output
    (tmp_path / "main.c").write_text(main)
    exe = tmp_path / "main"
    subprocess.run([GCC, *STRICT, "-I", str(tmp_path / "out"), str(tmp_path / "main.c"),
                    str(tmp_path / "out" / "mfsmc_controller.c"), "-o", str(exe), "-lm"], check=True)  # fmt: skip
    printed = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
    from mfsmc.scenarios import load_scenario

    law = load_scenario(tmp_path / "pitch.toml").controller
    expected = [law.step((0.1 * k, 0.0, 0.0), (0.0, 0.0, 0.0), dt=1e-3) for k in range(len(printed))]
    assert len(printed) == 5
    np.testing.assert_allclose([float(p) for p in printed], expected, rtol=1e-15, atol=0)


def test_cli_export_writes_both_files_and_refuses_bad_input(tmp_path: Path) -> None:
    runner = CliRunner()
    done = runner.invoke(cli, ["export-c", "mf-lin2-bl", "--out", str(tmp_path / "c"), "--name", "lin2", "--float"])
    assert done.exit_code == 0, done.output
    assert sorted(p.name for p in (tmp_path / "c").iterdir() if not p.name.startswith(".")) == ["lin2.c", "lin2.h"]
    assert "from mf-lin2-bl" in (tmp_path / "c" / "lin2.c").read_text() and "typedef float" in (tmp_path / "c" / "lin2.h").read_text()
    for args, message in [
        (["mb-slotine-bl"], "calls Python function(s) bound, fhat"),
        (["mf-lin2-sign", "--name", "2fast"], "name must be a C identifier"),
        (["mf-lin2-sign", "--name", "float"], "name must be a C identifier"),
    ]:
        out = tmp_path / "refused"
        bad = runner.invoke(cli, ["export-c", *args, "--out", str(out)])
        assert bad.exit_code == 2 and bad.output.startswith("mfsmc: error:") and message in bad.output, bad.output
        assert "Traceback" not in bad.output and not out.exists()  # nothing half-written


@pytest.mark.parametrize("target", ["host", "cortex-m4f", "cortex-m7"])
def test_a_target_sets_the_precision_and_its_makefile_fragment_builds_the_law(target: str, tmp_path: Path) -> None:
    """--target: the precision (float on the M4F), and NAME.mk whose compiler and flags build the law (with make,
    where the target's compiler is installed)."""
    runner = CliRunner()
    done = runner.invoke(cli, ["export-c", "mf-lin2-bl", "--out", str(tmp_path / "c"), "--name", "pitch", "--target", target])
    assert done.exit_code == 0, done.output
    header, fragment = (tmp_path / "c" / "pitch.h").read_text(), (tmp_path / "c" / "pitch.mk").read_text()
    assert ("typedef float" in header) == (target == "cortex-m4f")
    assert "-ffp-contract=off" in fragment and ("-mfpu=fpv4-sp-d16" in fragment) == (target == "cortex-m4f")
    compiler = re.search(r"^PITCH_CC \?= (\S+)$", fragment, re.M).group(1)  # type: ignore[union-attr]
    if shutil.which("make") is None or shutil.which(compiler) is None:
        pytest.skip(f"needs make and {compiler} to build with the fragment")
    (tmp_path / "Makefile").write_text("include c/pitch.mk\npitch.o: $(PITCH_SRC)\n\t$(PITCH_CC) $(PITCH_CFLAGS) "
                                       "$(PITCH_INCLUDE) -Wall -Werror -c $(PITCH_SRC) -o $@\n")  # fmt: skip
    subprocess.run(["make", "-s", "pitch.o"], cwd=tmp_path, check=True, capture_output=True, text=True)
    assert (tmp_path / "pitch.o").stat().st_size > 0


def test_export_refuses_a_target_it_does_not_know_or_a_precision_the_target_lacks(tmp_path: Path) -> None:
    runner = CliRunner()
    bad = runner.invoke(cli, ["export-c", "mf-lin2-bl", "--out", str(tmp_path / "x"), "--target", "cortex-m0"])
    assert bad.exit_code == 2 and "target must be one of ('host', 'cortex-m4f', 'cortex-m7')" in bad.output
    assert "Traceback" not in bad.output and len(bad.output.strip().splitlines()) == 1 and not (tmp_path / "x").exists()
    with pytest.raises(ValueError, match="single precision only"):
        export_c(TDC(2, 5.0), tmp_path / "y", 1e-3, real="double", target="cortex-m4f")
    assert not (tmp_path / "y").exists()
    float_m7 = export_c(TDC(2, 5.0), tmp_path / "z", 1e-3, real="float", target="cortex-m7")  # fpv5-d16 runs float too
    assert [p.name for p in float_m7] == ["mfsmc_controller.h", "mfsmc_controller.c", "mfsmc_controller.mk"]


def test_export_never_writes_over_a_file_it_did_not_write(tmp_path: Path) -> None:
    (tmp_path / "mfsmc_controller.c").write_text("/* the user's own */")
    with pytest.raises(ValueError, match="mfsmc did not write"):
        export_c(TDC(1, 5.0), tmp_path, 1e-3)
    with pytest.raises(ValueError, match="mfsmc did not write"):
        export_c(TDC(1, 5.0), tmp_path, 1e-3, force=True)  # beside other files, never over one
    assert (tmp_path / "mfsmc_controller.c").read_text() == "/* the user's own */"
    assert not (tmp_path / "mfsmc_controller.h").exists()


@pytest.mark.parametrize(("kwargs", "message"), [({"ts": 0.0}, "ts must be"), ({"ts": math.nan}, "ts must be"),
                                                 ({"real": "half"}, "real must be one of"), ({"name": "a-b"}, "C identifier")])  # fmt: skip
def test_bad_arguments_are_named(kwargs: dict, message: str, tmp_path: Path) -> None:
    args = {"ts": 1e-3, **kwargs}
    with pytest.raises(ValueError, match=message):
        export_c(TDC(2, 5.0), tmp_path / "x", **args)
    assert not (tmp_path / "x").exists()


def test_a_law_with_python_callbacks_is_refused() -> None:
    with pytest.raises(ValueError, match="cannot be expressed in C"):
        c_code(slotine_li_example(), 1e-3)
