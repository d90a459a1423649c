"""Where each controller breaks as the rotors lag: the true τ_m against the controller's τ̂/τ_m.

The engineer's question: my motors' time constant is about so much, and I may have it wrong by
a factor; which controller still flies? Every cell flies the vehicle with rotors of time
constant τ_m under a controller that believes τ̂ = ratio × τ_m, with the gains it was tuned with
on the vehicle as built (:mod:`mfsmc.uas.tune`), under RotorPy's motion-capture noise and
mfsmc's Dryden gusts, for each seed (its noise, gusts and start offset: :func:`~mfsmc.uas.scenario.seeded_flights`).
The τ_m axis holds the vehicle's own τ_m; the hover step starts 0.87 m off its target, as in
``mfsmc uas``. A controller that reads no τ̂ (SE3Control) is flown once per τ_m and its column
holds for every ratio. A cell **fails** when any seed crashes or misses the 0.1 m RMS tolerance.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.patches import Rectangle
from matplotlib.ticker import NullFormatter

from mfsmc.reporting import style
from mfsmc.uas.control import Built, controller
from mfsmc.uas.metrics import TOLERANCE, flight_metrics
from mfsmc.uas.scenario import (
    CONDITIONS,
    TRAJECTORIES,
    Options,
    check_name,
    seeded_flights,
    true_vehicle,
    vehicle_params,
)

TAU_M = (0.005, 0.01, 0.02, 0.036, 0.05, 0.072, 0.1, 0.14, 0.2)  # s
TAU_RATIO = (0.25, 0.5, 0.71, 1.0, 1.41, 2.0, 4.0)
CONTROLLERS = ("model_free", "indi", "se3")


def lag_map(vehicle: str = "crazyflie", gains: Mapping[str, Mapping[str, float]] | None = None,
            trajectories: Sequence[str] = ("hover_step", "circle"), tau_m: Sequence[float] = TAU_M,
            tau_ratio: Sequence[float] = TAU_RATIO, controllers: Sequence[str] = CONTROLLERS, seeds: int = 3,
            t_final: float = 10.0, jobs: int = 1, bbar_scale: Sequence[float] = (1.0,)) -> Any:  # fmt: skip
    """Fly every cell; an ``xarray.Dataset`` over (controller, trajectory, bbar_scale, tau_m, tau_ratio, seed).

    ``gains`` maps each controller to its gains (default: its defaults; ``mfsmc uas-map`` tunes them
    first). ``bbar_scale`` is b̄/b: every controller is told a mass and an inertia 1/bbar_scale times the
    vehicle's (for the model-free cascade, b̄ = 1/m and 1/I_i that many times the truth). Variables:
    ``rms_position_error`` (m, NaN where the seed crashed), ``crashed``, and per cell ``failed``. The
    vehicle's own τ_m is added to the τ_m axis when it is not on it.

    Examples
    --------
    >>> ds = lag_map("hummingbird", trajectories=["circle"], tau_m=[0.005], tau_ratio=[1.0], controllers=["model_free"],
    ...              seeds=1, t_final=3.0)
    >>> ds["failed"].squeeze().item(), ds.sizes["tau_m"]
    (False, 1)
    """
    import xarray as xr

    taus, ratios = check(vehicle, trajectories, tau_m, tau_ratio, controllers, seeds, t_final)
    scales = _axis("bbar_scale", bbar_scale)
    gains = dict(gains or {})
    tasks = [(vehicle, c, dict(gains.get(c, {})), t, float(b), taus, ratios, seeds, t_final)
             for c, t, b in itertools.product(controllers, trajectories, scales)]  # fmt: skip
    if jobs <= 1:
        results = [_panel(*task) for task in tasks]
    else:
        from mfsmc._processes import worker_pool

        with worker_pool(jobs) as pool:
            results = [f.result() for f in [pool.submit(_panel, *task) for task in tasks]]
    shape = (len(controllers), len(trajectories), scales.size, taus.size, ratios.size, seeds)
    rms = np.stack([r[0] for r in results]).reshape(shape)
    crashed = np.stack([r[1] for r in results]).reshape(shape)
    median = np.median(np.where(crashed, np.inf, rms), axis=-1)
    failed = crashed.any(axis=-1) | (median > TOLERANCE)
    dims = ("controller", "trajectory", "bbar_scale", "tau_m", "tau_ratio", "seed")
    return xr.Dataset(
        {"rms_position_error": (dims, rms, {"units": "m"}), "crashed": (dims, crashed), "failed": (dims[:-1], failed)},
        coords={"controller": list(controllers), "trajectory": list(trajectories), "bbar_scale": scales,
                "tau_m": ("tau_m", taus, {"units": "s"}),
                "tau_ratio": ratios, "seed": np.arange(seeds)},
        attrs={"vehicle": vehicle, "t_final": t_final, "nominal_tau_m": float(vehicle_params(vehicle)["tau_m"]), "tolerance": TOLERANCE,
               "sensing": "RotorPy's motion-capture noise", "wind": "mfsmc's Dryden gusts"},
    )  # fmt: skip


def check(vehicle: str, trajectories: Sequence[str], tau_m: Sequence[float], tau_ratio: Sequence[float],
          controllers: Sequence[str], seeds: int, t_final: float,
          bbar_scale: Sequence[float] = (1.0,)) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """A ``ValueError`` naming the first argument of :func:`lag_map` that is wrong; else its axes (τ_m with the
    vehicle's own τ_m, and τ̂/τ_m)."""
    params = vehicle_params(vehicle)
    if not trajectories or not controllers:
        raise ValueError("give at least one trajectory and one controller")
    for t in trajectories:
        check_name("trajectory", t, TRAJECTORIES)
    for c in controllers:
        controller(c)
    taus = np.unique(np.append(_axis("tau_m", tau_m), float(params["tau_m"])))
    ratios = _axis("tau_ratio", tau_ratio)
    _axis("bbar_scale", bbar_scale)
    if not (isinstance(seeds, int) and 1 <= seeds <= 100):
        raise ValueError(f"seeds must be a whole number from 1 to 100, got {seeds!r}")
    if not (3.0 <= t_final <= 600.0):
        raise ValueError(f"t_final must be 3 to 600 s (the errors are taken after 2 s), got {t_final}")
    return taus, ratios


def _axis(name: str, values: Sequence[float]) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64).ravel()
    if a.size == 0 or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"{name} must be one or more finite numbers > 0, got {list(values)}")
    if np.any(np.diff(a) <= 0):
        raise ValueError(f"{name} must increase, got {a.tolist()}")
    return a


def _panel(vehicle: str, name: str, gains: dict[str, float], trajectory: str, bbar: float, taus: np.ndarray,
           ratios: np.ndarray, seeds: int, t_final: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """One controller on one trajectory at one b̄/b: every τ_m × τ̂/τ_m, each seed flown."""
    params = vehicle_params(vehicle)
    told = {**params, **{k: float(params[k]) / bbar for k in ("mass", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz") if k in params}}
    spec = controller(name)
    condition = CONDITIONS["gusts"]
    rms, crashed = np.full((taus.size, ratios.size, seeds), np.nan), np.zeros((taus.size, ratios.size, seeds), dtype=bool)
    for i, tau in enumerate(taus):
        quad = true_vehicle({**params, "tau_m": float(tau)}, condition)
        for j, ratio in enumerate(ratios):
            if not spec.reads_rotor_model and j > 0:  # τ̂ is not read: the first ratio's flights hold for all
                rms[i, j], crashed[i, j] = rms[i, 0], crashed[i, 0]
                continue
            options = Options(tau_hat=float(ratio * tau))
            built = Built.of(spec, options.nominal(told, condition, spec.reads_rotor_model), **gains)
            for k, f in enumerate(seeded_flights(quad, built, trajectory, condition.wind, range(seeds), t_final,
                                                 options.sensing())):  # fmt: skip
                m = flight_metrics(f)
                crashed[i, j, k] = m["crashed"]
                rms[i, j, k] = np.nan if m["rms_position_error"] is None else m["rms_position_error"]
    return rms, crashed


def _log_edges(values: np.ndarray) -> np.ndarray:
    """The cells' edges on a log axis: geometric midpoints, the ends as far out again (a lone value ±√2)."""
    logs = np.log(np.asarray(values, dtype=np.float64))
    if logs.size == 1:
        return np.exp(logs[0] + np.array([-0.5, 0.5]) * np.log(2.0))
    mid = 0.5 * (logs[1:] + logs[:-1])
    return np.exp(np.concatenate([[2 * logs[0] - mid[0]], mid, [2 * logs[-1] - mid[-1]]]))


def draw_lag_map(ds: Any) -> Any:
    """log10 of the median RMS position error over τ_m × τ̂/τ_m, a panel per (trajectory, b̄/b) and controller;
    cells over the tolerance hatched, those where a seed crashed in vermilion; ★ the vehicle as built, τ_m known."""
    from mfsmc.uas.control import controller as spec_of

    paths, scales = list(ds["trajectory"].values), list(ds["bbar_scale"].values)
    rows, cols = len(paths) * len(scales), ds.sizes["controller"]
    fig, axes = style.new_figure(height=3.0 * rows + 0.8, width=3.3 * cols + 1.2, nrows=rows, ncols=cols,
                                 squeeze=False, sharex=True, sharey=True)  # fmt: skip
    taus, ratios = ds["tau_m"].values, ds["tau_ratio"].values
    errors = np.where(ds["crashed"].values, np.inf, ds["rms_position_error"].values)
    with np.errstate(divide="ignore"):
        median = np.log10(np.median(errors, axis=-1))  # a cell whose median seed crashed is drawn as crashed
    median[~np.isfinite(median)] = np.nan
    finite = median[np.isfinite(median)]
    lo = float(finite.min()) if finite.size else -3.0
    hi = max(lo + 1.0, min(float(finite.max()), 0.0)) if finite.size else 0.0
    mesh = None
    x_edges, y_edges = _log_edges(taus), _log_edges(ratios)
    for (r, (t, b)), (c, name) in itertools.product(enumerate(itertools.product(range(len(paths)), range(len(scales)))),
                                                    enumerate(ds["controller"].values)):  # fmt: skip
        ax = axes[r * cols + c]
        mesh = ax.pcolormesh(x_edges, y_edges, median[c, t, b].T, cmap="viridis", vmin=lo, vmax=hi, shading="flat")
        crashed = ds["crashed"].values[c, t, b].any(axis=-1).T
        ax.pcolormesh(x_edges, y_edges, np.where(crashed, 1.0, np.nan), cmap=ListedColormap([style.VERMILION]),
                      shading="flat")  # fmt: skip
        for j, i in zip(*np.nonzero(ds["failed"].values[c, t, b].T & ~crashed), strict=True):  # over the tolerance
            ax.add_patch(Rectangle((x_edges[i], y_edges[j]), x_edges[i + 1] - x_edges[i], y_edges[j + 1] - y_edges[j],
                                   fill=False, hatch="///", edgecolor="white", linewidth=0.0))  # fmt: skip
        ax.plot([ds.attrs["nominal_tau_m"]], [1.0], marker="*", color="white", markeredgecolor="black", markersize=11)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_yticks(ratios, [f"{v:g}" for v in ratios])
        told = "" if len(scales) == 1 and scales[0] == 1.0 else f", b̄/b = {scales[b]:g}"
        ax.set_title(f"{spec_of(str(name)).label}, {paths[t]}{told}", fontsize=9)
        if r == rows - 1:
            ax.set_xlabel(r"rotor time constant $\tau_m$ (s)")
        if c == 0:
            ax.set_ylabel(r"$\hat\tau/\tau_m$")
    if mesh is not None:
        fig.colorbar(mesh, ax=axes, label=r"$\log_{10}$ median RMS position error (m)", extend="max" if hi >= 0.0 else "neither")
    fig.suptitle(f"{ds.attrs['vehicle']} in gusts under motion-capture noise: where each controller breaks\n"
                 f"vermilion: a seed crashed; hatched: RMS above {ds.attrs['tolerance']:g} m; ★ as built", fontsize=10)  # fmt: skip
    return fig


def write_lag_map(ds: Any, stage: Path, figure_format: str = "png") -> list[Path]:
    """``lag_map.nc`` (the dataset), ``lag_map.json`` (its cells as rows) and the figure, into ``stage``."""
    ds.to_netcdf(stage / "lag_map.nc", engine="scipy")
    (stage / "lag_map.json").write_text(json.dumps(rows(ds), indent=1, allow_nan=False) + "\n", encoding="utf-8")
    figure = style.save(draw_lag_map(ds), stage / f"lag_map.{figure_format}", figure_format)
    return [stage / "lag_map.nc", stage / "lag_map.json", figure]


def rows(ds: Any) -> dict[str, Any]:
    """``{"vehicle", "nominal_tau_m", "cells": [{controller, trajectory, bbar_scale, tau_m, tau_ratio,
    median_rms_position_error, crashed_seeds, failed}, …]}``, the median ``null`` where a seed crashed."""
    cells = []
    dims = ("controller", "trajectory", "bbar_scale", "tau_m", "tau_ratio")
    for idx in itertools.product(*(range(ds.sizes[d]) for d in dims)):
        crashed = ds["crashed"].values[idx]
        rms = ds["rms_position_error"].values[idx]
        c, t, b, i, j = idx
        cells.append({"controller": str(ds["controller"].values[c]), "trajectory": str(ds["trajectory"].values[t]),
                      "bbar_scale": float(ds["bbar_scale"].values[b]), "tau_m": float(ds["tau_m"].values[i]),
                      "tau_ratio": float(ds["tau_ratio"].values[j]),
                      "median_rms_position_error": None if crashed.any() else float(np.median(rms)),
                      "crashed_seeds": int(crashed.sum()), "failed": bool(ds["failed"].values[idx])})  # fmt: skip
    return {"vehicle": ds.attrs["vehicle"], "nominal_tau_m": ds.attrs["nominal_tau_m"], "cells": cells}
