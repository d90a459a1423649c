"""The ``mfsmc uas`` report: what each controller knows, how each was tuned, and per cell the median and
90 % interval over the seeds, the failures counted — in uas.json, report.md and report.html."""

from __future__ import annotations

import base64
import html
import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc.uas.bench import Run, Setting
from mfsmc.uas.control import controller, information_table
from mfsmc.uas.metrics import SETTLE, TOLERANCE
from mfsmc.uas.tune import HF_WEIGHT, TUNE_SEEDS, Tuned

CONDITION_TITLES = {"calm": "calm", "gusts": "gusts", "rotorpy_gusts": "RotorPy's gusts", "heavy": "+30 % mass, gusts",
                    "tau_half": "τ̂ = τ_m/2, gusts", "tau_double": "τ̂ = 2τ_m, gusts", "k_eta_plus": "k_η +30 %, gusts",
                    "k_eta_minus": "k_η −30 %, gusts", "inertia_plus": "inertia +30 %, gusts",
                    "inertia_minus": "inertia −30 %, gusts", "com_offset": "CoM 10 % of an arm off, gusts",
                    "rate_250": "250 Hz, gusts", "rate_500": "500 Hz, gusts"}  # fmt: skip
QUANTILE_MEASURES = ("rms_position_error", "saturation", "hf_tv", "motor_power", "rms_tilt_error", "rms_yaw_error",
                     "thrust_margin")  # fmt: skip


def cells(runs: Sequence[Run]) -> list[dict[str, Any]]:
    """Per (setting, controller): the seeds flown, failed and crashed; per measure the median and the 5 % and
    95 % quantiles over the seeds (a crashed seed counts as an infinite error; ``None`` where the quantile is
    a crashed seed's)."""
    out = []
    key = lambda r: (r.setting.vehicle, r.setting.trajectory, r.setting.condition, r.controller)  # noqa: E731
    for (vehicle, trajectory, condition, name), group in itertools.groupby(runs, key=key):
        group = list(group)
        row: dict[str, Any] = {"vehicle": vehicle, "trajectory": trajectory, "condition": condition, "controller": name,
                               "seeds": len(group), "failed": sum(r.metrics["failed"] for r in group),
                               "crashed": sum(r.metrics["crashed"] for r in group)}  # fmt: skip
        for measure in QUANTILE_MEASURES:
            values = np.array([np.inf if r.metrics[measure] is None else r.metrics[measure] for r in group])
            qs = np.percentile(values, [50, 5, 95], method="inverted_cdf")
            row[measure] = {q: (None if not np.isfinite(v) else float(v)) for q, v in zip(("median", "p5", "p95"), qs, strict=True)}
        out.append(row)
    return out


def summary(runs: Sequence[Run], tuned: Sequence[Tuned], meta: Mapping[str, Any],
            rotorpy: Sequence[Mapping[str, Any]] | None = None) -> dict[str, Any]:  # fmt: skip
    """The JSON document: ``{"meta", "tuning", "cells", "runs"}``, and ``"rotorpy"`` (the flights in RotorPy itself
    beside the compiled ones, :func:`mfsmc.uas.bench.rotorpy_agreement`) when given."""
    doc = {"meta": dict(meta), "tuning": [t.row() for t in tuned], "cells": cells(runs), "runs": [r.row() for r in runs]}
    if rotorpy is not None:
        doc["rotorpy"] = [dict(r) for r in rotorpy]
    return doc


def _mm(v: float | None) -> str:
    return "—" if v is None else f"{v * 1000:.1f}"


def rms_cell(c: Mapping[str, Any]) -> str:
    """``median [p5–p95]`` in mm, and the failures out of the seeds when there were any."""
    q = c["rms_position_error"]
    text = "crashed" if q["median"] is None else f"{_mm(q['median'])} [{_mm(q['p5'])}–{_mm(q['p95'])}]"
    return text + (f" ({c['failed']}/{c['seeds']} failed)" if c["failed"] else "")


def tables(doc: Mapping[str, Any]) -> list[tuple[str, list[str], list[list[str]]]]:
    """The report's tables: (title, header, rows)."""
    names = list(dict.fromkeys(c["controller"] for c in doc["cells"]))
    labels = [controller(n).label for n in names]
    out = []
    tuning = [[controller(t["controller"]).label, t["vehicle"], f"{t['default_cost']:.4g}", f"{t['cost']:.4g}",
               ", ".join(t["at_edge"]) or "—", ", ".join(f"{k} = {v:.4g}" for k, v in t["gains"].items())]
              for t in doc["tuning"]]  # fmt: skip
    out.append(("Tuning", ["controller", "vehicle", "cost, defaults", "cost, tuned", "at a range's edge", "gains"], tuning))
    if "rotorpy" in doc:
        out.append(("RotorPy itself beside the compiled flight (seed 0, RotorPy's default integrator)",
                    ["vehicle", "trajectory", "condition", "controller", "RMS, compiled (mm)", "RMS, RotorPy (mm)",
                     "largest distance between the two (mm)"],
                    [[r["vehicle"], r["trajectory"], CONDITION_TITLES[r["condition"]], controller(r["controller"]).label,
                      _mm(r["compiled_rms_position_error"]), _mm(r["rotorpy_rms_position_error"]),
                      f"{r['largest_distance'] * 1000:.3g}"] for r in doc["rotorpy"]]))  # fmt: skip
    by = {(c["vehicle"], c["trajectory"], c["condition"], c["controller"]): c for c in doc["cells"]}
    for vehicle in dict.fromkeys(c["vehicle"] for c in doc["cells"]):
        settings_ = list(dict.fromkeys((c["trajectory"], c["condition"]) for c in doc["cells"] if c["vehicle"] == vehicle))
        rows = [[t, CONDITION_TITLES[cond], *(rms_cell(by[(vehicle, t, cond, n)]) if (vehicle, t, cond, n) in by else "—"
                                              for n in names)] for t, cond in settings_]  # fmt: skip
        out.append((f"{vehicle}: RMS position error (mm), median [5 %–95 %] over the seeds",
                    ["trajectory", "condition", *labels], rows))  # fmt: skip
        rotor_rows = []
        for (t, cond), n in itertools.product(settings_, names):
            c = by.get((vehicle, t, cond, n))
            if c is None:
                continue

            def med(measure: str, scale: float = 1.0, fmt: str = ".1f", c: Mapping[str, Any] = c) -> str:
                v = c[measure]["median"]
                return "—" if v is None else format(v * scale, fmt)

            rotor_rows.append([t, CONDITION_TITLES[cond], controller(n).label, med("saturation", 100.0), med("hf_tv", 1.0, ".0f"),
                               med("motor_power", 1.0, ".3g"), med("rms_tilt_error", 1.0, ".2f"), med("rms_yaw_error", 1.0, ".2f"),
                               med("thrust_margin", 100.0, ".0f")])  # fmt: skip
        out.append((f"{vehicle}: rotors and attitude (medians over the seeds)",
                    ["trajectory", "condition", "controller", "at a limit (%)", "HF-TV (rad/s per s)", "motor power (W)",
                     "tilt error RMS (°)", "yaw error RMS (°)", "thrust margin (%)"], rotor_rows))  # fmt: skip
    return out


def preamble(doc: Mapping[str, Any]) -> list[str]:
    m = doc["meta"]
    return [f"mfsmc {m['mfsmc']}: {m['flights']} flights of {m['t_final']:g} s on the compiled vehicle, {m['seeds']} seeds per cell "
            f"(motion-capture noise, gusts and a start offset from each seed, the same for every controller), "
            f"{m['wall_s']:.0f} s. Errors over t ≥ {SETTLE:g} s; a run fails when it crashes or its RMS position error "
            f"exceeds {TOLERANCE:g} m. Every controller was tuned with {m['budget']} gain sets, each flown on "
            f"{len(TUNE_SEEDS)} seeds of a tuning path no cell flies, for the same cost: RMS position error + "
            f"{HF_WEIGHT:g} m·s × HF-TV/(ϖ_max − ϖ_min); RotorPy's SE3Control with its own gains is not tuned. "
            f"Sensing: {_sensing(m)}."]  # fmt: skip


def _sensing(meta: Mapping[str, Any]) -> str:
    noise = "ideal (the true state)" if meta["noise"] == 0 else (
        "RotorPy's motion-capture noise" + ("" if meta["noise"] == 1 else f" × {meta['noise']:g}"))
    rotors = ("no controller measures rotor speeds" if meta.get("telemetry") is None else
              "the controllers with a rotor model read rotor telemetry (σ, quantum, rate: " + ", ".join(meta["telemetry"]) + ")")
    tau = "" if meta.get("tau_hat") is None else f"; every controller's τ̂ = {meta['tau_hat']:g} s"
    return f"{noise}; {rotors}{tau}"


def markdown(doc: Mapping[str, Any], figures: Sequence[Path]) -> str:
    lines = ["# mfsmc uas: the model-free cascade against the controllers drone engineers fly", "", *preamble(doc), "",
             "## What each controller knows of the vehicle", "", information_table(tuple(dict.fromkeys(
                 c["controller"] for c in doc["cells"]))), ""]  # fmt: skip
    for title, header, rows in tables(doc):
        lines += [f"## {title}", "", "| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows] + [""]
    lines += [f"![{p.stem}](figures/{p.name})" for p in figures]
    return "\n".join(lines) + "\n"


def page(doc: Mapping[str, Any], figures: Sequence[Path]) -> str:
    def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
        return ("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"
                + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows) + "</table>")  # fmt: skip

    names = tuple(dict.fromkeys(c["controller"] for c in doc["cells"]))
    info = [[item, *(controller(n).knows[item] for n in names)] for item in controller(names[0]).knows]
    parts = ["<!doctype html><meta charset='utf-8'><title>mfsmc uas</title><style>body{font-family:sans-serif;margin:2em}"
             "table{border-collapse:collapse;margin-bottom:1.5em}td,th{border:1px solid #ccc;padding:3px 8px}img{max-width:100%}"
             "</style><h1>The model-free cascade against the controllers drone engineers fly</h1>",
             *(f"<p>{html.escape(p)}</p>" for p in preamble(doc)), "<h2>What each controller knows of the vehicle</h2>",
             table(["", *(controller(n).label for n in names)], info)]  # fmt: skip
    for title, header, rows in tables(doc):
        parts += [f"<h2>{html.escape(title)}</h2>", table(header, rows)]
    for p in figures:
        parts.append(f'<img alt="{html.escape(p.stem)}" src="data:image/png;base64,{base64.b64encode(p.read_bytes()).decode()}">')
    return "".join(parts)


def figure(setting: Setting, flights: Mapping[str, Any], path: Path) -> Path:
    """The paths, the position errors and the rotor commands of seed 0 of one setting, a column per controller."""
    from mfsmc.reporting import style

    names = list(flights)
    fig, axes = style.new_figure(height=6.2, width=3.0 * len(names) + 0.8, nrows=2, ncols=len(names), squeeze=False)
    for i, name in enumerate(names):
        f = flights[name]
        top, bottom = axes[i], axes[len(names) + i]
        top.plot(f.reference.x[:, 0], f.reference.x[:, 1], "k--", lw=0.7)
        top.plot(f.x[:, 0], f.x[:, 1], lw=0.9)
        top.set_title(controller(name).label + (" — crashed" if f.crashed else ""), fontsize=9)
        top.set_aspect("equal", adjustable="datalim")
        bottom.plot(f.t, f.command, lw=0.4)
        bottom.set_xlabel("t (s)")
        if i == 0:
            top.set_ylabel("y (m)")
            bottom.set_ylabel("rotor commands (rad/s)")
    fig.suptitle(f"{setting.vehicle}, {setting.trajectory}, {CONDITION_TITLES[setting.condition]}: seed 0", fontsize=10)
    return style.save(fig, path, path.suffix.lstrip("."))


def write_report(doc: Mapping[str, Any], figure_flights: Mapping[Setting, Mapping[str, Any]], stage: Path,
                 figure_format: str = "png") -> None:  # fmt: skip
    """uas.json, report.md and report.html, and per setting in ``figure_flights`` its figure, into ``stage``."""
    import json

    (stage / "figures").mkdir(exist_ok=True)
    paths = [figure(s, flights, stage / "figures" / f"{s.vehicle}-{s.trajectory}-{s.condition}.{figure_format}")
             for s, flights in figure_flights.items()]  # fmt: skip
    (stage / "uas.json").write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    (stage / "report.md").write_text(markdown(doc, paths), encoding="utf-8")
    (stage / "report.html").write_text(page(doc, [p for p in paths if p.suffix == ".png"]), encoding="utf-8")

