"""Where the model-free cascade breaks: rotor lag τ_m × the b̄ scaling, with and without the applied wrench.

Every cell is one compiled flight (:func:`mfsmc.uas.flight.fly_compiled`) of the vehicle along
the trajectory, its rotors given the time constant τ_m, under the cascade of
:func:`mfsmc.uas.rotorpy_controller` with b̄ = ``bbar_scale`` × (1/m, 1/I_i). Two more axes say
what the cascade is told:

* ``feedback``: which loops take as u_{k-1} the wrench applied, rebuilt from the measured rotor
  speeds — ``both``, ``position``, ``attitude`` or ``none`` (then a law takes its own last output,
  as a plain time-delay estimator does);
* ``lag_inversion``: whether the mixer knows τ_m and commands the speed that brings each rotor
  to its target in one sample (``True``), or commands the target itself (``False``: the lag is
  then unmodelled, as a model-free law would have it).

A cell has **crashed** when the vehicle left the box or tipped over (:mod:`mfsmc.uas.bench`);
its errors are then missing (NaN, with ``crashed`` true) and ``flown`` says how long it lasted.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import ListedColormap

from mfsmc.reporting import style
from mfsmc.sweeps.boundary import cell_edges
from mfsmc.uas.bench import RATE, SETTLE, TRAJECTORIES, VEHICLES, make_trajectory, vehicle_params
from mfsmc.uas.cascade import rotorpy_controller
from mfsmc.uas.flight import Reference, fly_compiled
from mfsmc.uas.quadrotor import Quadrotor

FEEDBACK = {"both": ("position", "attitude"), "position": ("position",), "attitude": ("attitude",), "none": ()}
TAU_M = tuple(float(v) for v in np.geomspace(0.002, 0.2, 13))  # s
BBAR_SCALE = tuple(float(v) for v in np.geomspace(0.25, 16.0, 13))


def lag_map(vehicle: str = "crazyflie", trajectory: str = "circle", tau_m: Sequence[float] = TAU_M,
            bbar_scale: Sequence[float] = BBAR_SCALE, feedback: Sequence[str] = tuple(FEEDBACK),
            lag_inversion: Sequence[bool] = (True, False), t_final: float = 10.0, jobs: int = 1) -> Any:  # fmt: skip
    """Fly every cell; an ``xarray.Dataset`` over (lag_inversion, feedback, tau_m, bbar_scale).

    Variables: ``rms_position_error`` and ``max_position_error`` (m, over t ≥ 2 s; NaN where it
    crashed), ``crashed`` (bool) and ``flown`` (s: the last sample's time, ``t_final`` unless it crashed).
    ``jobs`` worker processes share the panels.

    Examples
    --------
    >>> ds = lag_map("crazyflie", tau_m=[0.072], bbar_scale=[1.0], feedback=["both", "none"],
    ...              lag_inversion=[True], t_final=3.0)
    >>> cell = ds.squeeze()   # the Crazyflie as built, with the applied wrench and without
    >>> cell["crashed"].values.tolist(), cell["flown"].values.round(2).tolist()
    ([False, True], [3.0, 0.57])
    """
    import xarray as xr

    if vehicle not in VEHICLES:
        raise ValueError(f"vehicle must be one of {VEHICLES}, got {vehicle!r}")
    if trajectory not in TRAJECTORIES:
        raise ValueError(f"trajectory must be one of {TRAJECTORIES}, got {trajectory!r}")
    taus = _axis("tau_m", tau_m, strictly_positive=False)
    scales = _axis("bbar_scale", bbar_scale, strictly_positive=True)
    unknown = [f for f in feedback if f not in FEEDBACK]
    if unknown or not feedback or len(set(feedback)) != len(feedback):
        raise ValueError(f"feedback must name some of {tuple(FEEDBACK)}, each once, got {list(feedback)}")
    inversions = [bool(v) for v in lag_inversion]
    if not inversions or len(set(inversions)) != len(inversions):
        raise ValueError(f"lag_inversion must hold True, False or both, each once, got {list(lag_inversion)}")
    if not (3.0 <= t_final <= 600.0):
        raise ValueError(f"t_final must be 3 to 600 s (the errors are taken after 2 s), got {t_final}")
    panels = list(itertools.product(inversions, list(feedback)))
    tasks = [(vehicle, trajectory, taus, scales, fb, inv, t_final) for inv, fb in panels]
    if jobs <= 1:
        results = [_panel(*task) for task in tasks]
    else:
        from mfsmc._processes import worker_pool

        with worker_pool(jobs) as pool:
            results = [f.result() for f in [pool.submit(_panel, *task) for task in tasks]]
    shape = (len(inversions), len(feedback), len(taus), len(scales))
    data = {name: np.stack([r[i] for r in results]).reshape(shape) for i, name in
            enumerate(("rms_position_error", "max_position_error", "crashed", "flown"))}  # fmt: skip
    dims = ("lag_inversion", "feedback", "tau_m", "bbar_scale")
    nominal = vehicle_params(vehicle)
    return xr.Dataset(
        {"rms_position_error": (dims, data["rms_position_error"], {"units": "m"}),
         "max_position_error": (dims, data["max_position_error"], {"units": "m"}),
         "crashed": (dims, data["crashed"].astype(bool)),
         "flown": (dims, data["flown"], {"units": "s"})},
        coords={"lag_inversion": inversions, "feedback": list(feedback), "tau_m": ("tau_m", taus, {"units": "s"}),
                "bbar_scale": scales},
        attrs={"vehicle": vehicle, "trajectory": trajectory, "t_final": t_final, "nominal_tau_m": float(nominal["tau_m"]),
               "rate": RATE, "settle": SETTLE},
    )  # fmt: skip


def _axis(name: str, values: Sequence[float], strictly_positive: bool) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64).ravel()
    if a.size == 0 or not np.all(np.isfinite(a)) or np.any(a < 0) or (strictly_positive and np.any(a == 0)):
        bound = "> 0" if strictly_positive else ">= 0"
        raise ValueError(f"{name} must be one or more finite numbers {bound}, got {list(values)}")
    if np.any(np.diff(a) <= 0):
        raise ValueError(f"{name} must increase, got {a.tolist()}")
    return a


def _panel(vehicle: str, trajectory: str, taus: np.ndarray, scales: np.ndarray, feedback: str, inversion: bool,
           t_final: float) -> tuple[np.ndarray, ...]:  # fmt: skip
    """One (feedback, lag_inversion) panel: every τ_m × b̄ scale, flown."""
    params = vehicle_params(vehicle)
    traj, _ = make_trajectory(trajectory)
    reference = Reference.sample(traj, 1.0 / RATE, t_final)
    out = [np.full((taus.size, scales.size), np.nan) for _ in range(4)]
    for (i, tau), (j, scale) in itertools.product(enumerate(taus), enumerate(scales)):
        ctrl = rotorpy_controller({**params, "tau_m": tau if inversion else 0.0}, rate=RATE,
                                  applied_feedback=FEEDBACK[feedback], bbar_scale=scale)  # fmt: skip
        flight = fly_compiled(Quadrotor.from_rotorpy(params, tau_m=tau), ctrl, reference)
        rms, most = flight.rms_position_error, flight.max_position_error
        out[0][i, j] = np.nan if rms is None else rms
        out[1][i, j] = np.nan if most is None else most
        out[2][i, j] = float(flight.crashed)
        out[3][i, j] = flight.t[-1] if flight.t.size else 0.0
    return tuple(out)


def draw_lag_map(ds: Any) -> Any:
    """log10 RMS position error over τ_m × b̄ scale (1 m and more in one colour), crashed cells in
    vermilion; one panel per (lag_inversion, feedback); the vehicle's own τ_m and b̄ = 1/m, 1/I marked."""
    rows, cols = ds.sizes["lag_inversion"], ds.sizes["feedback"]
    fig, axes = style.new_figure(height=3.2 * rows + 0.6, width=3.4 * cols + 1.2, nrows=rows, ncols=cols,
                                 squeeze=False, sharex=True, sharey=True)  # fmt: skip
    taus, scales = ds["tau_m"].values, ds["bbar_scale"].values
    err = np.log10(ds["rms_position_error"].values)
    finite = err[np.isfinite(err)]
    lo = float(finite.min()) if finite.size else -3.0
    hi = max(lo + 1.0, min(float(finite.max()), 0.0)) if finite.size else 0.0  # 1 m and more: all one colour
    mesh = None
    for (r, inversion), (c, fb) in itertools.product(enumerate(ds["lag_inversion"].values),
                                                     enumerate(ds["feedback"].values)):  # fmt: skip
        ax = axes[r * cols + c]
        crashed = ds["crashed"].values[r, c].T
        mesh = ax.pcolormesh(cell_edges(taus), cell_edges(scales), err[r, c].T, cmap="viridis", vmin=lo, vmax=hi,
                             shading="flat")  # fmt: skip
        ax.pcolormesh(cell_edges(taus), cell_edges(scales), np.where(crashed, 1.0, np.nan),
                      cmap=ListedColormap([style.VERMILION]), shading="flat")  # fmt: skip
        ax.plot([ds.attrs["nominal_tau_m"]], [1.0], marker="*", color="white", markeredgecolor="black", markersize=11)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"fed back: {fb}; lag {'inverted' if inversion else 'unmodelled'}", fontsize=9)
        if r == rows - 1:
            ax.set_xlabel(r"rotor time constant $\tau_m$ (s)")
        if c == 0:
            ax.set_ylabel(r"$\bar b$ / nominal")
    if mesh is not None:
        fig.colorbar(mesh, ax=axes, label=r"$\log_{10}$ RMS position error (m)", extend="max" if hi >= 0.0 else "neither")
    fig.suptitle(f"{ds.attrs['vehicle']}, {ds.attrs['trajectory']}: where the model-free cascade breaks "
                 f"(vermilion: crashed; ★ the vehicle as built)", fontsize=10.5)  # fmt: skip
    return fig


def write_lag_map(ds: Any, stage: Path, figure_format: str = "png") -> list[Path]:
    """``lag_map.nc`` (the dataset), ``lag_map.json`` (its cells as rows) and the figure, into ``stage``."""
    ds.to_netcdf(stage / "lag_map.nc", engine="scipy")
    (stage / "lag_map.json").write_text(json.dumps(rows(ds), indent=1, allow_nan=False) + "\n", encoding="utf-8")
    figure = style.save(draw_lag_map(ds), stage / f"lag_map.{figure_format}", figure_format)
    return [stage / "lag_map.nc", stage / "lag_map.json", figure]


def rows(ds: Any) -> dict[str, Any]:
    """``{"vehicle", "trajectory", "cells": [{lag_inversion, feedback, tau_m, bbar_scale, rms_position_error,
    max_position_error, crashed, flown}, …]}``, errors ``null`` where it crashed."""
    cells = []
    for idx in itertools.product(*(range(ds.sizes[d]) for d in ("lag_inversion", "feedback", "tau_m", "bbar_scale"))):
        sel = dict(zip(("lag_inversion", "feedback", "tau_m", "bbar_scale"), idx, strict=True))
        cell = ds.isel(sel)
        crashed = bool(cell["crashed"])

        def value(name: str, cell: Any = cell, crashed: bool = crashed) -> float | None:
            return None if crashed else float(cell[name])

        cells.append({"lag_inversion": bool(cell["lag_inversion"]), "feedback": str(cell["feedback"].values),
                      "tau_m": float(cell["tau_m"]), "bbar_scale": float(cell["bbar_scale"]),
                      "rms_position_error": value("rms_position_error"),
                      "max_position_error": value("max_position_error"), "crashed": crashed,
                      "flown": float(cell["flown"])})  # fmt: skip
    return {"vehicle": ds.attrs["vehicle"], "trajectory": ds.attrs["trajectory"], "cells": cells}
