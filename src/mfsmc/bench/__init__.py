"""The speed benchmark: the mf-lin2-sign case, compiled, in pure Python and in C.

Run it with ``mfsmc bench`` or ``python -m mfsmc.bench``. Figures are the best
of several runs; the one-off cost of the first call (compiling, or loading
the compiled loop from the disk cache) is reported apart.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc._processes import last_error_line, run_child
from mfsmc._validation import check_count
from mfsmc.actuators.actuator import Actuator
from mfsmc.controllers.channels import PerChannel
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.controllers.open_loop import ConstantInput
from mfsmc.plants.builtin import mck_linear
from mfsmc.plants.plant import Plant
from mfsmc.references.reference import Sine
from mfsmc.sensors.sensor import Sensor
from mfsmc.simulation.kernels import tier
from mfsmc.simulation.simulate import simulate

STEPS = 300_000
TS = 1e-4


def mck_drift(t: float, x: np.ndarray) -> float:
    """2ẍ + 0.8ẋ + 2x = u written as a user would: f = −(0.8ẋ + 2x)/2."""
    return -(0.8 * x[1] + 2.0 * x[0]) / 2.0


@dataclass
class BenchReport:
    """What one benchmark run measured (times in ms, per-step figures in ns)."""

    steps: int
    repeats: int
    first_call_ms: float
    compiled_ms: float
    compiled_ns_per_step: float
    parameters_ns_per_step: float  # the built-in mck-linear: the same plant, m, c, k read at run time
    python_steps: int
    python_ns_per_step: float
    c_fresh_ns_per_step: float | None
    c_reuse_ns_per_step: float | None
    c_reuse_parameters_ns_per_step: float | None  # the C with m, c, k read at run time (PARAMETERS_AT_RUN_TIME)
    c_compiler: str | None
    x_final_python: float
    x_final_c: float | None
    sensor_ns_per_step: float
    actuator_ns_per_step: float
    both_ns_per_step: float
    arm_ns_per_step: float
    arm_plant_ns_per_step: float
    step_us: dict[str, float | None]
    new_drift_compile_s: float
    first_tier_ns_per_step: float
    new_drift_specialised_compile_s: float
    arm_first_tier_ns_per_step: float
    new_arm_drift_compile_s: float
    new_arm_drift_specialised_compile_s: float
    first_run: dict[str, float] | None
    exported_c_step_ns: float | None = None

    @property
    def speedup_over_python(self) -> float:
        return self.python_ns_per_step / self.compiled_ns_per_step

    def as_dict(self) -> dict[str, object]:
        d = asdict(self)
        d["speedup_over_python"] = self.speedup_over_python
        d["arm_ratio"] = self.arm_ns_per_step / self.compiled_ns_per_step
        for name in ("fresh", "reuse"):
            c = getattr(self, f"c_{name}_ns_per_step")
            d[f"ratio_to_c_{name}"] = None if c is None else self.compiled_ns_per_step / c
            d[f"first_tier_ratio_to_c_{name}"] = None if c is None else self.first_tier_ns_per_step / c
        c = self.c_reuse_parameters_ns_per_step
        d["parameters_ratio_to_c_reuse_parameters"] = None if c is None else self.parameters_ns_per_step / c
        return d


# The models whose cost the benchmark shows: noise on every channel with ẍ estimated through the
# filtered difference, and an actuator with limits, a rate limit and a lag.
BENCH_SENSOR = Sensor(noise_std=[1e-7, 1e-6, 0.0], seed=1, measured_up_to=1, estimator="filtered", cutoff=200.0)
BENCH_ACTUATOR = Actuator(limits=(-10.0, 10.0), rate_limit=1e4, lag=1e-3)


def _case(t_final: float) -> tuple[Plant, ModelFreeSMC, Sine, float]:
    return Plant(2, mck_drift, gain=0.5, name="mck (user function)"), ModelFreeSMC(2, lam=20.0, eta=0.1), Sine(), t_final


def _arm() -> tuple[Any, Any, list[Sine]]:
    """The two-link arm of the shipped example: two joints, B̄ the inverse inertia at q = (0, π/2)."""
    from mfsmc.plants.builtin import two_link_arm

    arm = two_link_arm()
    bbar = arm.B(0.0, np.array([0.0, 0.0, math.pi / 2, 0.0]))
    refs = [Sine(0.5), Sine(0.5, offset=math.pi / 2)]
    return arm, ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, input_gain=bbar), refs


def step_costs(repeats: int, calls: int = 50_000) -> dict[str, float | None]:
    """µs per real-time ``step()`` call of each law, and of a ``simple_pid.PID`` call (None when not installed).

    Each is called in a Python loop with a tuple measurement and reference,
    as a user's control loop would; best of ``repeats`` loops of ``calls``, the laws taking turns.
    """
    import timeit

    from mfsmc.controllers import PID, TDC, IntelligentPID

    meas, ref = (0.01, 0.0, 0.2), (0.0, 0.0, 0.0)
    laws = {"model_free": ModelFreeSMC(2, 20.0, 0.1), "model_free (boundary layer)":
            ModelFreeSMC(2, 20.0, 0.1, switching="boundary_layer"), "tdc": TDC(2, 20.0),
            "ipid": IntelligentPID(2, 1.0, 10.0, 1.0, 2.0), "pid": PID(1.0, 0.1, 0.05)}  # fmt: skip
    calls_of: dict[str, Callable[[], object]] = {}
    try:
        from simple_pid import PID as SimplePID

        reference = SimplePID(1.0, 0.1, 0.05, setpoint=0.0, sample_time=None)
        calls_of["simple_pid.PID"] = lambda: reference(0.3, dt=1e-3)
    except ImportError:
        pass
    for name, law in laws.items():
        for _ in range(100):  # the first call compiles, or loads; the fast path is armed after a few
            law.step(meas, ref, dt=1e-3)
        calls_of[name] = lambda law=law: law.step(meas, ref, dt=1e-3)
    timers = {name: (lambda fn=fn: timeit.timeit(fn, number=calls) / calls * 1e6) for name, fn in calls_of.items()}
    out: dict[str, float | None] = {"simple_pid.PID": None, **interleaved(timers, repeats)}
    return out


_FRESH = itertools.count()


def new_drift_compile(specialised: bool = False, channels: bool = False) -> float:
    """Seconds the first ``simulate`` of a drift never seen before spends before its first sample.

    The drift is the benchmark's mass-spring-damper (with ``channels``, the
    two-link arm's, its input matrix a function of the state) with a damping
    no earlier call used. It runs on the first-tier loop, as a new drift
    does: the loop for the law is the one already cached, as it is for a user
    who edits a plant, and the drift compiles alone, in memory. With
    ``specialised``, on the loop specialised to it, built from nothing in a
    temporary cache directory (removed after). The figure is the first run of
    a 10 ms horizon less a second one.
    """
    damping = 1e-3 * (next(_FRESH) + 1)
    if channels:
        from mfsmc.plants.builtin import two_link_arm_drift

        arm, ctrl, ref = _arm()

        def arm_drift(t: float, x: np.ndarray, p: np.ndarray) -> tuple[float, float]:
            f = two_link_arm_drift(t, x, p)
            return f[0] - damping * x[1], f[1] - damping * x[3]

        plant, known = Plant(order=(2, 2), drift=arm_drift, gain=arm.gain_function, params=arm.params), arm
    else:

        def drift(t: float, x: np.ndarray) -> float:
            return -((0.8 + damping) * x[1] + 2.0 * x[0]) / 2.0

        plant, ctrl, ref = Plant(2, drift, gain=0.5), ModelFreeSMC(2, lam=20.0, eta=0.1), Sine()
        known = _case(0.01)[0]

    def run() -> object:
        return simulate(plant, ctrl, ref, 0.01, TS)

    if not specialised:
        with tier("first"):
            simulate(known, ctrl, ref, 0.01, TS)  # the law's first-tier loop: compiled, or loaded
            return _best(run, 1) - _best(run, 3)
    with tempfile.TemporaryDirectory(prefix="mfsmc-bench-") as tmp, _cache_in(tmp), tier("specialised"):
        return _best(run, 1) - _best(run, 3)


@contextmanager
def _cache_in(directory: str) -> Iterator[None]:
    """``$MFSMC_CACHE_DIR`` set to ``directory`` in the block, and as it was after."""
    saved = os.environ.get("MFSMC_CACHE_DIR")
    os.environ["MFSMC_CACHE_DIR"] = directory
    try:
        yield
    finally:
        if saved is None:
            del os.environ["MFSMC_CACHE_DIR"]
        else:
            os.environ["MFSMC_CACHE_DIR"] = saved


def first_run(cases: Sequence[str] = (), t_final: float | None = None, pairs: int = 2) -> dict[str, float]:
    """Seconds of ``mfsmc reproduce`` as a fresh install runs it, then again, and their ratio.

    Each pair is two new processes sharing two empty temporary directories as
    Numba's and mfsmc's compile caches (removed after): the first compiles
    everything, the second loads it. The pairs run one after the other and
    the best of each kind is kept (a run takes seconds, and this machine's
    speed drifts by more than the compiling costs over a minute). ``cases``
    and ``t_final`` are ``reproduce``'s (default: the whole study).

    Raises
    ------
    RuntimeError
        When a ``reproduce`` run fails (its last line of error output said).
    """
    command = [sys.executable, "-m", "mfsmc", "reproduce", *cases, *([] if t_final is None else ["--t-final", str(t_final)])]
    best = {"cold": math.inf, "warm": math.inf}
    for _ in range(check_count("pairs", pairs)):
        with tempfile.TemporaryDirectory(prefix="mfsmc-first-run-") as tmp:
            env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp, "numba")), "MFSMC_CACHE_DIR": str(Path(tmp, "mfsmc"))}
            for run in ("cold", "warm"):
                start = time.perf_counter()
                done = run_child([*command, "--out", str(Path(tmp, run))], env)
                best[run] = min(best[run], time.perf_counter() - start)
                if done.returncode != 0:
                    raise RuntimeError(f"mfsmc reproduce failed in the first-run benchmark: {last_error_line(done)}")
    return {"reproduce_cold_s": best["cold"], "reproduce_warm_s": best["warm"], "cold_over_warm": best["cold"] / best["warm"]}


def _on(name: str, fn: Callable[[], object]) -> Callable[[], object]:
    """``fn`` run with every drift on the loop of tier ``name`` (:func:`mfsmc.simulation.kernels.tier`)."""

    def run() -> object:
        with tier(name):
            return fn()

    return run


def _twice(fn: Callable[[], object]) -> float:
    fn()
    return _best(fn, 1)


def _best(fn: object, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()  # type: ignore[operator]
        best = min(best, time.perf_counter() - start)
    return best


def c_compiler(compiler: str | None = None) -> str | None:
    """The C compiler for the yardsticks: the one given, else gcc, else cc; None when there is none.

    Raises
    ------
    ValueError
        When ``compiler`` is given and is neither a program on PATH nor an executable file.
    """
    if compiler is None:
        return shutil.which("gcc") or shutil.which("cc")
    found = shutil.which(compiler)
    if found is None:
        raise ValueError(f"--cc {compiler!r}: no such C compiler (give a name on PATH or the path of an executable)")
    return found


@contextmanager
def built_c(source: str, cc: str, flags: Sequence[str]) -> Iterator[Callable[..., list[str]]]:
    """Build the shipped C file ``source`` with ``cc`` and ``flags``; yields run(*args) → its stdout's words."""
    with tempfile.TemporaryDirectory() as tmp, resources.as_file(resources.files("mfsmc.bench").joinpath(source)) as src:
        exe = Path(tmp) / Path(source).stem
        built = subprocess.run([cc, *flags, "-o", str(exe), str(src), "-lm"], capture_output=True, text=True)
        if built.returncode != 0:
            first = next((line for line in built.stderr.splitlines() if line.strip()), f"exit code {built.returncode}")
            raise ValueError(f"the C compiler {cc} could not build {source}: {first.strip()}")

        def run(*args: object) -> list[str]:
            return subprocess.run([str(exe), *map(str, args)], check=True, capture_output=True, text=True).stdout.split()

        yield run


def exported_c_step(cc: str, repeats: int) -> float:
    """ns per call of the benchmark's law exported by :func:`mfsmc.export_c` and built with ``cc -O2``."""
    from mfsmc.deploy import export_c

    with tempfile.TemporaryDirectory() as tmp:
        export_c(ModelFreeSMC(2, lam=20.0, eta=0.1), tmp, TS)
        with built_c("exported_step.c", cc, ["-O2", "-I", tmp, str(Path(tmp) / "mfsmc_controller.c")]) as run:
            return float(run(repeats)[0])


def interleaved(timers: dict[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    """The best of ``repeats`` rounds of each timer, the timers taking turns within each round.

    On a shared machine the speed drifts over seconds; timers that take turns
    see the same drift, so their ratios hold even when their figures move.
    """
    best = dict.fromkeys(timers, math.inf)
    for _ in range(repeats):
        for name, timer in timers.items():
            best[name] = min(best[name], timer())
    return best


def benchmark(repeats: int = 7, python_steps: int = 20_000, c: bool = True, compiler: str | None = None,
              reproduce: bool = True) -> BenchReport:  # fmt: skip
    """Time the mf-lin2-sign case (300,000 steps, every signal recorded).

    Parameters
    ----------
    repeats : int
        Runs per figure; the best is kept.
    python_steps : int
        Steps of the pure-Python run (it is slow; the figure is per step).
    c : bool
        Also build and time the C loop (needs a C compiler).
    compiler : str, optional
        The C compiler (default gcc, else cc).
    reproduce : bool
        Also time a fresh install's first ``mfsmc reproduce`` against the next
        (:func:`first_run`: the best of two pairs of runs, about a minute).
    """
    plant, ctrl, ref, t_final = _case(STEPS * TS)
    start = time.perf_counter()
    result = simulate(plant, ctrl, ref, t_final, TS)
    first = time.perf_counter() - start
    py = _best(lambda: simulate(plant, ctrl, ref, python_steps * TS, TS, settle=0.0, compiled=False), max(1, repeats // 3))
    arm, arm_ctrl, arm_refs = _arm()

    def case_of(plant: Plant, **models: object) -> Callable[[], object]:  # on the loop specialised to the drift
        return _on("specialised", lambda: simulate(plant, ctrl, ref, t_final, TS, **models))  # type: ignore[arg-type]

    def case(**models: object) -> Callable[[], object]:
        return case_of(plant, **models)

    no_law = PerChannel([ConstantInput(2, 0.0)] * 2)
    runs: dict[str, Callable[[], object]] = {
        "compiled": case(),
        "first_tier": _on("first", lambda: simulate(plant, ctrl, ref, t_final, TS)),
        "parameters": case_of(mck_linear()),  # the same plant, its m, c, k read from its parameters at run time
        "sensor": case(sensor=BENCH_SENSOR),
        "actuator": case(actuator=BENCH_ACTUATOR),
        "both": case(sensor=BENCH_SENSOR, actuator=BENCH_ACTUATOR),
        "arm": _on("specialised", lambda: simulate(arm, arm_ctrl, arm_refs, t_final, TS)),
        "arm_first_tier": _on("first", lambda: simulate(arm, arm_ctrl, arm_refs, t_final, TS)),
        # the same arm with no law (a zero torque per joint): what integrating and recording the plant costs alone
        "arm_plant": _on("specialised", lambda: simulate(arm, no_law, arm_refs, t_final, TS)),
    }
    for fn in runs.values():
        fn()  # compile, or load from the cache
    # Each turn runs twice and keeps the second: a run in a loop of runs, its memory the last one's.
    timers: dict[str, Callable[[], float]] = {name: (lambda fn=fn: _twice(fn) / STEPS * 1e9) for name, fn in runs.items()}
    cc = c_compiler(compiler) if c else None
    x_final_c = None
    with contextlib.ExitStack() as stack:
        if cc is not None:
            run = stack.enter_context(built_c("mf_lin2_sign.c", cc, ["-O2"]))
            x_final_c = float(run(1, "fresh")[1])
            timers["c_fresh"] = lambda: float(run(1, "fresh")[0])
            timers["c_reuse"] = lambda: float(run(2, "reuse")[0])  # its first run touches the arrays and is not kept
            at_run_time = stack.enter_context(built_c("mf_lin2_sign.c", cc, ["-O2", "-DPARAMETERS_AT_RUN_TIME"]))
            timers["c_reuse_parameters"] = lambda: float(at_run_time(2, "reuse", *plant.param_array)[0])
        ns = interleaved(timers, repeats)
    step_us = step_costs(repeats)
    exported_ns = None if cc is None else exported_c_step(cc, repeats)
    few, fewer = range(min(3, repeats)), range(min(2, repeats))  # compiles are long: the best of at most 3, or 2
    compile_s = min(new_drift_compile() for _ in few)
    specialised_compile_s = min(new_drift_compile(specialised=True) for _ in few)
    arm_compile_s = min(new_drift_compile(channels=True) for _ in few)
    arm_specialised_compile_s = min(new_drift_compile(specialised=True, channels=True) for _ in fewer)
    return BenchReport(
        steps=STEPS,
        repeats=repeats,
        first_call_ms=first * 1e3,
        compiled_ms=ns["compiled"] * STEPS / 1e6,
        compiled_ns_per_step=ns["compiled"],
        parameters_ns_per_step=ns["parameters"],
        python_steps=python_steps,
        python_ns_per_step=py / python_steps * 1e9,
        c_fresh_ns_per_step=ns.get("c_fresh"),
        c_reuse_ns_per_step=ns.get("c_reuse"),
        c_reuse_parameters_ns_per_step=ns.get("c_reuse_parameters"),
        c_compiler=cc,
        x_final_python=float(result.x[-1, 0]),
        x_final_c=x_final_c,
        sensor_ns_per_step=ns["sensor"],
        actuator_ns_per_step=ns["actuator"],
        both_ns_per_step=ns["both"],
        arm_ns_per_step=ns["arm"],
        arm_plant_ns_per_step=ns["arm_plant"],
        step_us=step_us,
        new_drift_compile_s=compile_s,
        first_tier_ns_per_step=ns["first_tier"],
        new_drift_specialised_compile_s=specialised_compile_s,
        arm_first_tier_ns_per_step=ns["arm_first_tier"],
        new_arm_drift_compile_s=arm_compile_s,
        new_arm_drift_specialised_compile_s=arm_specialised_compile_s,
        first_run=first_run(pairs=min(2, repeats)) if reproduce else None,
        exported_c_step_ns=exported_ns,
    )


def format_report(r: BenchReport) -> str:
    """The benchmark as a small table."""

    def row(label: str, ns: float, extra: str = "", total: bool = True) -> str:
        ms = f"{ns * r.steps / 1e6:9.2f} ms" if total else " " * 12
        return f"  {label:<44} {ms} {ns:9.1f} ns/step{extra}"

    lines = [
        f"mf-lin2-sign, {r.steps:,} steps, every signal recorded; best of {r.repeats}",
        f"  {'first call (compile, or load from the disk cache)':<44} {r.first_call_ms:9.1f} ms",
        row("mfsmc.simulate, compiled", r.compiled_ns_per_step),
        row("  the built-in mck-linear (m, c, k at run time)", r.parameters_ns_per_step),
        row("  a new drift's first loop (drift by address)", r.first_tier_ns_per_step,
            f"  ({r.first_tier_ns_per_step / r.compiled_ns_per_step:.2f}x)"),
        row(f"same loop in pure Python ({r.python_steps:,} steps)", r.python_ns_per_step,
            f"  ({r.speedup_over_python:,.0f}x slower)", total=False),
    ]  # fmt: skip
    c, c_parameters = r.c_reuse_ns_per_step, r.c_reuse_parameters_ns_per_step
    if r.c_fresh_ns_per_step is not None and c is not None and c_parameters is not None:
        lines += [
            row("C loop, gcc -O2, new output arrays", r.c_fresh_ns_per_step,
                f"  (simulate / C = {r.compiled_ns_per_step / r.c_fresh_ns_per_step:.2f})"),
            row("C loop, gcc -O2, reused output arrays", c,
                f"  (simulate / C = {r.compiled_ns_per_step / c:.2f}; first loop {r.first_tier_ns_per_step / c:.2f})"),
            row("  m, c, k read at run time", c_parameters,
                f"  (built-in mck-linear / C = {r.parameters_ns_per_step / c_parameters:.2f})"),
            f"  x(t_final): mfsmc {r.x_final_python:.9e}, C {r.x_final_c:.9e}",
        ]  # fmt: skip
    else:
        lines.append("  C loop: not run (--no-c, or no C compiler found)")
    base = r.compiled_ns_per_step
    lines += [
        "  the cost of the realism models (same case, compiled):",
        row("  + Sensor (noise, filtered estimate of ẍ)", r.sensor_ns_per_step, f"  ({r.sensor_ns_per_step / base:.2f}x)"),
        row("  + Actuator (limits, rate limit, lag)", r.actuator_ns_per_step, f"  ({r.actuator_ns_per_step / base:.2f}x)"),
        row("  + both", r.both_ns_per_step, f"  ({r.both_ns_per_step / base:.2f}x)"),
        "  real-time step() per call, from a Python loop (µs):",
        *[f"    {name:<42} {'not installed' if us is None else f'{us:6.2f} µs'}" for name, us in r.step_us.items()],
        f"    {'model_free exported to C (export-c, -O2)':<42} "
        + ("not run" if r.exported_c_step_ns is None else f"{r.exported_c_step_ns / 1e3:6.3f} µs"),
        "  many channels (same horizon, compiled):",
        row("  two-link arm, 2 joints (two-link-arm example)", r.arm_ns_per_step, f"  ({r.arm_ns_per_step / base:.2f}x)"),
        row("    on the first-tier loop (drift and B by address)", r.arm_first_tier_ns_per_step,
            f"  ({r.arm_first_tier_ns_per_step / r.arm_ns_per_step:.2f}x the arm)"),
        row("  the same arm, no law (its plant alone)", r.arm_plant_ns_per_step,
            f"  ({r.arm_plant_ns_per_step / base:.2f}x)"),
        "  compiling:",
        f"    {'a new drift: first simulate, before sample 0':<42} {r.new_drift_compile_s:6.2f} s",
        f"    {'  its own loop, when it is compiled':<42} {r.new_drift_specialised_compile_s:6.2f} s",
        f"    {'a new drift of the arm (B a function of x)':<42} {r.new_arm_drift_compile_s:6.2f} s",
        f"    {'  its own loop, when it is compiled':<42} {r.new_arm_drift_specialised_compile_s:6.2f} s",
    ]
    if r.first_run is not None:
        f = r.first_run
        lines.append(f"    {'mfsmc reproduce: fresh install, next run':<42} {f['reproduce_cold_s']:6.1f} s, "
                     f"{f['reproduce_warm_s']:.1f} s  ({f['cold_over_warm']:.2f}x)")  # fmt: skip
    return "\n".join(lines)


def format_sweep_report(f: dict[str, Any]) -> str:
    """The sweep benchmark (``python -m mfsmc.bench.sweep``'s figures) as a few lines."""
    rate = f["trajectory_steps_per_s"]
    head = (f"batched sweep loop, mf-lin2-sign, {f['cells']:,} cells × {f['steps']:,} steps, "
            f"every metric streamed, {f['threads']} threads; best of {f['repeats']} turns")  # fmt: skip
    ours = (f"  {'mfsmc.simulate_batch':<44} {f['wall_s']:9.2f} s {rate / 1e6:7.0f} M trajectory-steps/s"
            f"  peak memory {f['peak_rss_mb']:.0f} MB")  # fmt: skip
    lines = [head, f"  {'first call (compile, or load from the disk cache)':<44} {f['first_call_s']:9.2f} s", ours]
    if "c_wall_s" in f:
        c_rate, fused_rate = f["c_trajectory_steps_per_s"], f["c_contracted_trajectory_steps_per_s"]
        lines += [
            f"  {'same work in C (bench/mf_lin2_sign_sweep.c)':<44} {f['c_wall_s']:9.2f} s "
            f"{c_rate / 1e6:7.0f} M trajectory-steps/s  (mfsmc / C = {rate / c_rate:.2f})",
            f"    built with {f['c_compiler']}: every product and sum rounded, as mfsmc computes",
            f"  {'the same C with contraction (fused a·b + c)':<44} {f['c_contracted_wall_s']:9.2f} s "
            f"{fused_rate / 1e6:7.0f} M trajectory-steps/s  (mfsmc / C = {rate / fused_rate:.2f})",
            f"  check, middle cell (max |x̃| after settling, Σ|Δu|): mfsmc {f['check']}, C {f['c_check']}",
        ]  # fmt: skip
    else:
        lines.append("  C loop: not run (--no-c, or no C compiler found)")
    return "\n".join(lines)
