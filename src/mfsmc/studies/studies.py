"""Studies of where the law breaks, each a few figures, a JSON and one finding.

Five run the mf-lin2 plant (2ẍ + 0.8ẋ + 2x = u) at λ = 20, η = K = 0.1,
x_d = sin(πt/2), changing one thing; the float32 study runs the law's float32
twin (its exported C) on the thesis's model-free cases, the two-link arm and a
grid of Ts and |x|. ``quick`` runs fewer points over shorter horizons, for a
smoke check.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mfsmc._output import output_directory
from mfsmc.reporting import style
from mfsmc.actuators.actuator import Actuator
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.controllers.tde import TDEStabilityWarning
from mfsmc.disturbances.disturbance import FunctionDisturbance, StepDisturbance
from mfsmc.plants.builtin import mck_linear
from mfsmc.references.reference import Sine
from mfsmc.reporting.decimate import minmax_decimate
from mfsmc.sensors.sensor import Sensor
from mfsmc.simulation.result import SimulationResult
from mfsmc.simulation.simulate import simulate


@dataclass
class StudyResult:
    """What a study found: one line, the numbers behind it and its figures."""

    name: str
    finding: str
    data: dict[str, Any]
    figures: dict[str, Figure] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"study": self.name, "finding": self.finding, "data": self.data}


def _law(switching: str = "sign", **kw: Any) -> ModelFreeSMC:
    return ModelFreeSMC(2, lam=20.0, eta=0.1, switching=switching, **kw)


def _figure() -> tuple[Figure, Any]:
    fig, (ax,) = style.new_figure(rows=1)
    ax.grid(True, which="both", linewidth=0.3, alpha=0.6)
    return fig, ax


def _err(r: SimulationResult) -> float | None:
    return None if r.diverged else r.metrics["max_abs_error"][0]


def gain_study(quick: bool = False) -> StudyResult:
    """Tracking error and u's total variation against b/b̄, through the TDE limit at 2."""
    import warnings

    ratios = np.round(np.arange(0.1, 2.41, 0.3 if quick else 0.05), 4)
    horizon = 2.0 if quick else 5.0
    rows = []
    for ratio in ratios:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TDEStabilityWarning)  # the study crosses the limit on purpose
            r = simulate(mck_linear().with_gain(float(ratio)), _law(input_gain=1.0), Sine(), horizon, 1e-4)
        rows.append({"ratio": float(ratio), "diverged": r.diverged, "failed": r.metrics["failed"], "t_diverged": r.t_diverged,
                     "max_abs_error": _err(r), "u_total_variation": None if r.diverged else r.metrics["u_total_variation"]})  # fmt: skip
    stable = [row["ratio"] for row in rows if not row["diverged"]]
    unstable = [row["ratio"] for row in rows if row["diverged"]]
    last_stable = max(stable) if stable else None
    first_unstable = min(unstable) if unstable else None
    failing = [row["ratio"] for row in rows if row["failed"] and not row["diverged"]]
    finding = (f"stable up to b/b̄ = {last_stable:g}, diverged from {first_unstable:g} on: the TDE limit "
               f"0 < b/b̄ < 2 holds to the grid's {ratios[1] - ratios[0]:.2g}"
               + (f"; ran on but did not track at b/b̄ = {', '.join(f'{r:g}' for r in failing)}" if failing else ""))  # fmt: skip
    fig, ax = _figure()
    ok = [row for row in rows if not row["diverged"]]
    ax.semilogy([r_["ratio"] for r_ in ok], [r_["max_abs_error"] for r_ in ok], "o-", label="max |x − x_d|")
    ax2 = ax.twinx()
    ax2.semilogy([r_["ratio"] for r_ in ok], [r_["u_total_variation"] for r_ in ok], "s--", color=style.ORANGE, label="TV(u)")
    for row in rows:
        if row["diverged"]:
            ax.axvline(row["ratio"], color=style.VERMILION, alpha=0.25, linewidth=3)
    ax.axvline(2.0, color="k", linestyle=":", label=r"$b/\bar{b} = 2$")
    ax.set_xlabel(r"$b/\bar{b}$")
    ax.set_ylabel(r"$\max|\tilde{x}|$ after 1 s")
    ax2.set_ylabel(r"$\sum|\Delta u|$ (total variation of u)")
    ax.set_title("mf-lin2: input-gain mismatch (shaded: diverged)")
    ax.legend(loc="upper left")
    return StudyResult("gain", finding, {"horizon": horizon, "rows": rows, "last_stable": last_stable,
                                         "first_unstable": first_unstable}, {"gain": fig})  # fmt: skip


ESTIMATORS: dict[str, Callable[[float], Sensor]] = {
    "difference": lambda s: Sensor(noise_std=[0.0, s, 0.0], measured_up_to=1, estimator="difference", seed=1),
    "filtered": lambda s: Sensor(noise_std=[0.0, s, 0.0], measured_up_to=1, estimator="filtered", cutoff=100.0, seed=1),
    # L must cover the jump of ẍ at every sample (the held input steps): 1e4 is the best of 10 … 1e4 without noise.
    "levant": lambda s: Sensor(noise_std=[0.0, s, 0.0], measured_up_to=1, estimator="levant", L=1e4, seed=1),
}


def noise_study(quick: bool = False) -> StudyResult:
    """Tracking error and TV(u) against the noise σ on ẋ, with ẍ estimated by each estimator (layer law)."""
    sigmas = [1e-7, 1e-6, 1e-5] if quick else [1e-8, 3e-8, 1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4]
    horizon = 2.0 if quick else 5.0
    rows = []
    for name, make in ESTIMATORS.items():
        for sigma in sigmas:
            r = simulate(mck_linear(), _law("boundary_layer"), Sine(), horizon, 1e-4, sensor=make(sigma))
            rows.append({"estimator": name, "sigma": sigma, "diverged": r.diverged, "failed": r.metrics["failed"], "max_abs_error": _err(r),
                         "u_total_variation": None if r.diverged else r.metrics["u_total_variation"]})  # fmt: skip
    at = sigmas[-1] if quick else 1e-5
    tv = {row["estimator"]: row["u_total_variation"] for row in rows if row["sigma"] == at}
    err = {row["estimator"]: row["max_abs_error"] for row in rows if row["sigma"] == sigmas[0]}
    ratio = tv["difference"] / tv["filtered"] if tv["difference"] and tv["filtered"] else float("nan")
    finding = (f"at σ = {at:g} on ẋ the filtered estimator (100 Hz) cuts u's total variation {ratio:.1f}x against raw "
               f"differences, but at σ = {sigmas[0]:g} its lag costs accuracy ({err['filtered']:.2g} against "
               f"{err['difference']:.2g}); Levant's differentiator pairs badly with the held input "
               f"(TV {tv['levant']:.3g}, error {err['levant']:.2g})")  # fmt: skip
    figs = {}
    for metric, label in (("max_abs_error", "max |x − x_d| after 1 s"), ("u_total_variation", "u total variation")):
        fig, ax = _figure()
        for name in ESTIMATORS:
            pts = [(row["sigma"], row[metric]) for row in rows if row["estimator"] == name and row[metric] is not None]
            ax.loglog(*zip(*pts, strict=True), "o-", label=name) if pts else None
        ax.set_xlabel(r"noise $\sigma$ on $\dot{x}$")
        ax.set_ylabel(label)
        ax.set_title("mf-lin2: noise on ẋ, ẍ estimated: " + ("tracking" if metric == "max_abs_error" else "chattering"))
        style.legend_outside(ax)
        figs[f"noise_{metric}"] = fig
    return StudyResult("noise", finding, {"horizon": horizon, "rows": rows}, figs)


def sampling_study(quick: bool = False) -> StudyResult:
    """Tracking error against the sample period Ts, with the slope of the log–log fit."""
    periods = [1e-4, 3e-4, 1e-3] if quick else [2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3]
    horizon = 3.0 if quick else 10.0
    rows = []
    for switching in ("sign", "boundary_layer"):
        for ts in periods:
            r = simulate(mck_linear(), _law(switching), Sine(), horizon, ts)
            rows.append({"switching": switching, "ts": ts, "diverged": r.diverged, "failed": r.metrics["failed"], "max_abs_error": _err(r)})
    slopes = {}
    fig, ax = _figure()
    for switching in ("sign", "boundary_layer"):
        pts = [(row["ts"], row["max_abs_error"]) for row in rows if row["switching"] == switching and row["max_abs_error"]]
        x, y = np.log10([p[0] for p in pts]), np.log10([p[1] for p in pts])
        slope, intercept = np.polyfit(x, y, 1)
        slopes[switching] = float(slope)
        ax.loglog([p[0] for p in pts], [p[1] for p in pts], "o", label=f"{switching}: slope {slope:.2f}")
        ax.loglog([p[0] for p in pts], 10 ** (intercept + slope * x), "-", color=ax.lines[-1].get_color(), alpha=0.6)
    ax.set_xlabel(r"sample period $T_s$ (s)")
    ax.set_ylabel(r"$\max|\tilde{x}|$ after 1 s")
    ax.set_title("mf-lin2: error against the sample period (log–log fit)")
    style.legend_outside(ax)
    finding = (f"max |x − x_d| grows as Ts^{slopes['sign']:.2f} under the sign law and Ts^{slopes['boundary_layer']:.2f} "
               "with the boundary layer")  # fmt: skip
    return StudyResult("sampling", finding, {"horizon": horizon, "rows": rows, "slopes": slopes}, {"sampling": fig})


def delay_study(quick: bool = False) -> StudyResult:
    """With and without one sample of computation delay, sign and boundary-layer laws."""
    horizon = 2.0 if quick else 10.0
    rows = []
    runs: dict[tuple[str, int], SimulationResult] = {}
    for switching in ("sign", "boundary_layer"):
        for delay in (0, 1):
            r = simulate(mck_linear(), _law(switching), Sine(), horizon, 1e-4, computation_delay=delay)
            runs[(switching, delay)] = r
            rows.append({"switching": switching, "computation_delay": delay, "diverged": r.diverged, "failed": r.metrics["failed"],
                         "max_abs_error": _err(r), "u_total_variation": None if r.diverged else r.metrics["u_total_variation"]})  # fmt: skip
    factor = {sw: (runs[(sw, 1)].metrics["max_abs_error"][0] / runs[(sw, 0)].metrics["max_abs_error"][0]
                   if not runs[(sw, 1)].diverged else math.inf) for sw in ("sign", "boundary_layer")}  # fmt: skip
    finding = (f"one sample of computation delay multiplies the position error by {factor['sign']:.2g} under the sign "
               f"law and by {factor['boundary_layer']:.2g} with the boundary layer")  # fmt: skip
    fig, ax = _figure()
    for (switching, delay), r in runs.items():
        t, e = minmax_decimate(r.t, np.abs(r.error[:, 0]), 1200)
        ax.semilogy(t, np.maximum(e, 1e-12), linewidth=0.7, label=f"{switching}, delay {delay}")
    ax.set_xlabel("$t$ (s)")
    ax.set_ylabel(r"$|\tilde{x}|$")
    ax.set_title("mf-lin2: one sample of computation delay")
    style.legend_outside(ax)
    return StudyResult("delay", finding, {"horizon": horizon, "rows": rows, "factor": factor}, {"delay": fig})


def saturation_study(quick: bool = False) -> StudyResult:
    """A push the actuator cannot meet: saturation, then recovery with applied or commanded input fed back."""
    horizon = 6.0 if quick else 8.0
    push = FunctionDisturbance(lambda t: np.where((t >= 2.0) & (t < 2.5), -8.0, 0.0))
    runs = {fb: simulate(mck_linear(), _law(reaching_gain=5.0), Sine(), horizon, 1e-4, settle=0.5, disturbance=push,
                         actuator=Actuator(limits=(-8.0, 8.0), feedback=fb)) for fb in ("applied", "commanded")}  # fmt: skip
    data: dict[str, Any] = {"horizon": horizon, "limits": [-8.0, 8.0], "push": {"on": [2.0, 2.5], "value": -8.0}}
    for fb, r in runs.items():
        back = np.abs(r.error[:, 0]) < 1e-6
        after = np.nonzero((r.t > 2.5) & back)[0]
        # the first time after the push from which the error stays below 1e-6
        stays = next((int(i) for i in after if back[i:].all()), None)
        data[fb] = {"recovered_at": None if stays is None else float(r.t[stays]),
                    "final_error": float(abs(r.error[-1, 0])), "max_abs_u_commanded": float(np.abs(r.u_commanded).max())}  # fmt: skip
    a, c = data["applied"], data["commanded"]
    rec = f"back within 1e-6 at t = {a['recovered_at']:.2f} s" if a["recovered_at"] else "not back within 1e-6"
    crec = f"back at t = {c['recovered_at']:.2f} s" if c["recovered_at"] else f"never back (error {c['final_error']:.2g} at the end)"
    finding = (f"with the applied input fed back the loop is {rec} after the push ends at 2.5 s; with the commanded one it is "
               f"{crec}, its command wound up to {c['max_abs_u_commanded']:.2g}")  # fmt: skip
    figs = {}
    fig, ax = _figure()
    for fb, r in runs.items():
        t, e = minmax_decimate(r.t, np.abs(r.error[:, 0]), 1200)
        ax.semilogy(t, np.maximum(e, 1e-12), linewidth=0.8, label=f"{fb} input fed back")
    ax.axvspan(2.0, 2.5, color=style.VERMILION, alpha=0.15, label="push")
    ax.set_xlabel("$t$ (s)")
    ax.set_ylabel(r"$|\tilde{x}|$")
    ax.set_title("mf-lin2: actuator saturation and anti-windup")
    style.legend_outside(ax)
    figs["saturation_error"] = fig
    fig, ax = _figure()
    for fb, r in runs.items():
        t, u = minmax_decimate(r.t, r.u, 1200)
        ax.plot(t, u, linewidth=0.8, label=f"applied u ({fb} fed back)")
    ax.set_xlabel("$t$ (s)")
    ax.set_ylabel("$u$")
    ax.set_title("mf-lin2: the applied input under limits ±8")
    style.legend_outside(ax)
    figs["saturation_input"] = fig
    return StudyResult("saturation", finding, data, figs)


def _pair(plant: Any, law: Any, reference: Any, horizon: float, ts: float, **kw: Any) -> dict[str, Any]:
    """The run in float64 and with the law's float32 twin: max |x − x_d| after settle and TV(u) of each."""
    out: dict[str, Any] = {}
    for precision in ("float64", "float32"):
        r = simulate(plant, law, reference, horizon, ts, law_precision=precision, **kw)
        err = None if r.diverged else float(np.max(r.metrics["max_abs_error"][0] if r.u.ndim == 1 else
                                                   [row[0] for row in r.metrics["max_abs_error"]]))  # fmt: skip
        out[precision] = {"max_abs_error": err, "u_total_variation": None if r.diverged else
                          float(np.sum(r.metrics["u_total_variation"])), "failed": bool(np.any(r.metrics["failed"]))}  # fmt: skip
    e64, e32 = out["float64"]["max_abs_error"], out["float32"]["max_abs_error"]
    out["error_ratio"] = None if not (e64 and e32) else e32 / e64
    return out


BREAKS = 2.0  # float32 "breaks" a run whose error is more than this many times the float64 run's


def _float32_cases(quick: bool) -> list[dict[str, Any]]:
    """The float32 study's first part: each thesis case (a model-based one has no C) and the two-link arm, both ways."""
    from mfsmc.plants.builtin import two_link_arm
    from mfsmc.scenarios import THESIS_CASES, thesis_case

    cases: list[dict[str, Any]] = []
    for case_id in THESIS_CASES:
        case = thesis_case(case_id)
        if case_id.startswith("mb-"):
            cases.append({"case": case_id, "exported": False})  # a model-based law calls Python: it has no C
            continue
        horizon, settle = case._horizon(0.5 if quick else None)
        cases.append({"case": case_id, "exported": True, "ts": case.ts, "horizon": horizon,
                      **_pair(case.plant, case.controller, case.reference, horizon, case.ts, x0=case.x0, settle=settle)})  # fmt: skip
    arm = two_link_arm()
    arm_law = ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=[0.2, 0.3], switching=["sign", "boundary_layer"],
                           input_gain=arm.B(0.0, np.array([0.0, 0.0, math.pi / 2, 0.0])), u_limits=(-40.0, 40.0))  # fmt: skip
    arm_horizon = 0.5 if quick else 10.0
    cases.append({"case": "two-link-arm", "exported": True, "ts": 1e-3, "horizon": arm_horizon,
                  **_pair(arm, arm_law, [Sine(0.5), Sine(0.5, offset=math.pi / 2)], arm_horizon, 1e-3)})  # fmt: skip
    return cases


def float32_study(quick: bool = False) -> StudyResult:
    """The law in float32 (its exported C, as on a Cortex-M4F) against float64: the thesis's model-free cases and the
    two-link arm, then where float32 breaks as Ts shrinks and |x| grows against the error it must resolve."""
    import warnings

    from mfsmc.deploy.twin import float32_twin

    cases = _float32_cases(quick)
    periods = [1e-3, 1e-4] if quick else [1e-3, 1e-4, 1e-5, 1e-6]
    offsets = [0.0, 100.0] if quick else [0.0, 1.0, 10.0, 100.0, 1000.0]
    grid = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TDEStabilityWarning)
        for switching in ("sign", "boundary_layer"):
            for ts in periods:
                for offset in offsets:  # a spring-less plant: x_d = offset + sin(πt/2) asks nothing more of u
                    horizon = min(0.5, 5e3 * ts) if quick else min(2.0, 2e5 * ts)
                    pair = _pair(mck_linear(k=0.0), _law(switching), Sine(offset=offset), horizon, ts, settle=horizon / 2)
                    grid.append({"lam": 20.0, "switching": switching, "ts": ts, "offset": offset, "horizon": horizon,
                                 **pair})  # fmt: skip
    for switching in ("sign", "boundary_layer"):
        for lam in [] if quick else [5.0, 80.0]:  # λ at the grid's breaking edge, Ts = 1e-5, |x| ≈ 10 (λ = 20: the grid's)
            pair = _pair(mck_linear(k=0.0), _law(switching).replace(lam=lam), Sine(offset=10.0), 2.0, 1e-5, settle=1.0)
            grid.append({"lam": lam, "switching": switching, "ts": 1e-5, "offset": 10.0, "horizon": 2.0, **pair})
    loads = []
    for switching in ("sign", "boundary_layer"):
        for load in (0.0, 100.0):  # a constant push u must hold (u ≈ 2·load): u_{k-1} + Δu with Δu ≪ |u|
            ts, horizon = (1e-4, 0.5) if quick else (1e-5, 1.0)
            pair = _pair(mck_linear(), _law(switching), Sine(), horizon, ts, settle=horizon / 2,
                         disturbance=StepDisturbance(-load))  # fmt: skip
            loads.append({"switching": switching, "ts": ts, "load": load, "horizon": horizon, **pair})
    fixed = []
    for switching in ("sign", "boundary_layer"):
        for offset in [100.0] if quick else [10.0, 100.0, 1000.0]:  # the errors handed in, not x and x_d
            row = next(r for r in grid if (r["switching"], r["ts"], r["offset"]) == (switching, 1e-4, offset))
            horizon, ts = row["horizon"], row["ts"]  # beside the grid's own runs of x and x_d
            errors = simulate(mck_linear(k=0.0), float32_twin(_law(switching), ts, errors=True), Sine(offset=offset), horizon,
                              ts, settle=horizon / 2, compiled=False)  # fmt: skip
            e = float(errors.metrics["max_abs_error"][0])
            fixed.append({"switching": switching, "ts": ts, "offset": offset,
                          **{k: row[k] for k in ("float64", "float32", "error_ratio")},
                          "float32_errors": {"max_abs_error": e}, "errors_ratio": e / row["float64"]["max_abs_error"]})  # fmt: skip
    broken = [row for row in grid if row["error_ratio"] and row["error_ratio"] > BREAKS]
    ratios = [c["error_ratio"] for c in cases if c.get("error_ratio")]
    tv = [c["float32"]["u_total_variation"] / c["float64"]["u_total_variation"] for c in cases if c.get("error_ratio")]
    where = []
    for switching in ("sign", "boundary_layer"):
        mine = [r for r in broken if r["switching"] == switching and r["lam"] == 20.0]
        edges = [f"Ts = {ts:g} s from |x| ≈ {min(r['offset'] for r in mine if r['ts'] == ts):g}"
                 for ts in periods if any(r["ts"] == ts for r in mine)]  # fmt: skip
        worst = max(r["error_ratio"] for r in grid if r["switching"] == switching and r["error_ratio"])
        where.append(f"the {switching} law " + (f"at {', '.join(edges)}" if edges else f"nowhere (at most {worst:.3g}×)"))
    finding = (f"on the thesis's model-free cases and the arm, max |x − x_d| in float32 is {min(ratios):.3g}–"
               f"{max(ratios):.3g}× float64's and TV(u) {min(tv):.3g}–{max(tv):.3g}×; float32 breaks (error > {BREAKS:g}× "
               f"float64's) for {'; for '.join(where)}; handing the law the errors instead of x and x_d brings it back "
               f"to {max(r['errors_ratio'] for r in fixed):.3g}× float64's or better")  # fmt: skip
    fig = float32_figure(grid)
    return StudyResult("float32", finding, {"breaks": BREAKS, "cases": cases, "grid": grid, "loads": loads,
                                            "errors_in": fixed}, {"float32": fig})  # fmt: skip


def float32_figure(grid: list[dict[str, Any]]) -> Figure:
    """The float32 study's figure from its grid rows (``study.json``'s ``data.grid``): float32's error over
    float64's against |x|, a line per law and Ts (λ = 20)."""
    fig, ax = _figure()
    for switching, marker in (("sign", "o"), ("boundary_layer", "s")):
        for ts in sorted({r["ts"] for r in grid}, reverse=True):
            rows = [r for r in grid if r["switching"] == switching and r["ts"] == ts and r["lam"] == 20.0 and r["error_ratio"]]
            ax.semilogy([max(r["offset"], 0.1) for r in rows], [r["error_ratio"] for r in rows], marker + "-",
                        linewidth=0.8, label=f"{switching}, Ts = {ts:g} s")  # fmt: skip
    ax.set_xscale("log")
    ax.axhline(BREAKS, color=style.VERMILION, linewidth=0.8, linestyle="--", label=f"breaks: {BREAKS:g}×")
    ax.set_xlabel(r"$|x|$ (the reference's offset; 0 drawn at 0.1)")
    ax.set_ylabel(r"$\max|\tilde{x}|$, float32 / float64")
    ax.set_title("mf-lin2, no spring: float32 against float64")
    style.legend_outside(ax)
    return fig


STUDIES: dict[str, Callable[[bool], StudyResult]] = {
    "gain": gain_study,
    "noise": noise_study,
    "sampling": sampling_study,
    "delay": delay_study,
    "saturation": saturation_study,
    "float32": float32_study,
}


def run_study(name: str, quick: bool = False) -> StudyResult:
    """Run a study by name (see :data:`STUDIES`)."""
    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; the studies are {list(STUDIES)}")
    return STUDIES[name](quick)


def write_study(result: StudyResult, out: Path, force: bool = False, fmt: str = "png") -> list[Path]:
    """Write study.json and the figures (png, svg or pdf) into ``out`` (whole, or not at all; only over mfsmc's own)."""
    if fmt not in style.FORMATS:
        raise ValueError(f"figure format must be one of {style.FORMATS}, got {fmt!r}")
    with output_directory(out, force) as tmp:
        (tmp / "study.json").write_text(json.dumps(result.as_dict(), indent=2, allow_nan=False) + "\n", encoding="utf-8")
        for name, fig in result.figures.items():
            style.save(fig, tmp / f"{name}.{fmt}", fmt)
    return [out / "study.json", *(out / f"{n}.{fmt}" for n in result.figures)]
