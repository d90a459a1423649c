"""Five studies on the thesis's second-order linear case, each a few figures, a JSON and one finding.

Every study runs the mf-lin2 plant (2ẍ + 0.8ẋ + 2x = u) at λ = 20, η = K = 0.1,
x_d = sin(πt/2), changing one thing. ``quick`` runs fewer points over shorter
horizons, for a smoke check.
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
from mfsmc.disturbances.disturbance import FunctionDisturbance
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


STUDIES: dict[str, Callable[[bool], StudyResult]] = {
    "gain": gain_study,
    "noise": noise_study,
    "sampling": sampling_study,
    "delay": delay_study,
    "saturation": saturation_study,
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
