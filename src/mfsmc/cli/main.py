"""``mfsmc`` subcommands: each parses its arguments and calls the library."""

from __future__ import annotations

import contextlib
import importlib.util
import json
import math
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Sequence
from functools import wraps
from pathlib import Path
from typing import Any, TypeVar

import click

from mfsmc._version import __version__

F = TypeVar("F", bound=Callable[..., Any])


@contextlib.contextmanager
def user_code() -> Any:
    """While mfsmc runs the user's code (importing their modules, their drifts): what it prints goes to stderr,
    so that stdout carries only mfsmc's own output (one JSON object under --json)."""
    with contextlib.redirect_stdout(sys.stderr):
        yield


class UserError(click.ClickException):
    """A one-line error for bad input: printed as ``mfsmc: error: …``, exit code 2, no traceback."""

    exit_code = 2

    def show(self, file: Any = None) -> None:
        click.echo(f"mfsmc: error: {self.format_message()}", err=True)


def user_errors(fn: F) -> F:
    """Turn the library's ValueError and TypeError for bad input, and MemoryError and OSError, into one line."""

    from mfsmc.simulation.failure import UserFunctionError

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except UserFunctionError as err:  # the user's code raised: say which function, what and when
            raise UserError(str(err)) from None
        except (ValueError, TypeError) as err:
            raise UserError(str(err)) from None
        except MemoryError:
            raise UserError("out of memory: the run needs more memory than this machine could give it; shorten "
                            "it, record less (--record-every), or lower MFSMC_MEMORY_LIMIT to be stopped before "
                            "it starts") from None  # fmt: skip
        except OSError as err:
            where = f": {err.filename}" if err.filename else ""
            raise UserError(f"{err.strerror or err}{where}") from None

    return wrapper  # type: ignore[return-value]


FIGURE_FORMAT = click.option("--format", "figure_format", type=click.Choice(["png", "svg", "pdf"]), default="png",
                             show_default=True, help="The figures' file format.")  # fmt: skip
JOBS = click.option("--jobs", type=click.IntRange(1, 64), default=None, metavar="N",
                    help="Worker processes (default: one per core, at most 2).")  # fmt: skip
FORCE = click.option("--force", is_flag=True,
                     help="Write into OUT even when it holds files mfsmc did not write (beside them; none is touched).")  # fmt: skip


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="mfsmc")
def cli() -> None:
    """The model-free sliding mode controller: reproduce the thesis, run scenarios, benchmark.

    \b
    mfsmc reproduce           run the thesis's ten cases, write ./mfsmc-report/
    mfsmc run FILE.toml       run one scenario file
    mfsmc study NAME          gain | noise | sampling | delay | saturation | float32
    mfsmc sweep FILE.toml     a parameter sweep and its boundary map
    mfsmc list                the shipped cases and built-in plants
    mfsmc compare             the league: the laws you would otherwise pick, tuned alike
    mfsmc tune FILE.toml      the league's tuner on your scenario: a tuned scenario file
    mfsmc export-c FILE.toml  the scenario's law as C99 for the real loop
    mfsmc uas                 quadrotors: the model-free cascade against SE3, PX4-style and INDI
    mfsmc uas-map             where each quadrotor controller breaks: rotor lag τ_m × τ̂/τ_m
    mfsmc bench               the speed benchmark
    """


def claims_line(claims: dict[str, dict[str, Any]]) -> str:
    """``5 of 5 claims hold``, or ``2 hold, 1 does not, 2 not decided`` when not all are decided."""
    verdicts = [c["holds"] for c in claims.values()]
    held, failed, open_ = verdicts.count(True), verdicts.count(False), verdicts.count(None)
    if open_ == 0 and failed == 0:
        return f"{held} of {len(verdicts)} claims hold"
    parts = [f"{held} hold"]
    if failed:
        parts.append(f"{failed} {'does' if failed == 1 else 'do'} not")
    if open_:
        parts.append(f"{open_} not decided (their cases were not all run)")
    return "claims: " + ", ".join(parts)


def _split_cases(values: Sequence[str]) -> list[str]:
    return [c for v in values for c in v.split(",") if c]


@cli.command()
@click.option("--out", type=click.Path(path_type=Path), default=Path("mfsmc-report"), show_default=True,
              help="Report directory: mfsmc's files of an earlier report there are replaced when the run succeeds.")  # fmt: skip
@click.option("--cases", multiple=True, metavar="ID[,ID…]",
              help="Cases to run (repeat the option or separate with commas); default all ten. See `mfsmc list`.")  # fmt: skip
@click.argument("case_ids", nargs=-1, metavar="[ID]...")
@click.option("--t-final", type=float, default=None, metavar="S", help="A shorter horizon than the thesis's 30 s.")
@click.option("--no-figures", is_flag=True, help="Skip the figures (summary.json and the reports only).")
@click.option("--jobs", type=click.IntRange(1, 64), default=None, metavar="N",
              help="Worker processes for the cases (default: one per core, at most 2).")  # fmt: skip
@FIGURE_FORMAT
@FORCE
@user_errors
def reproduce(out: Path, cases: Sequence[str], case_ids: Sequence[str], t_final: float | None, no_figures: bool,
              jobs: int | None, figure_format: str, force: bool) -> None:  # fmt: skip
    """Reproduce the thesis's simulation study and write a report.

    Runs the thesis's ten cases at its settings (Ts = 1e-4 s, 30 s, λ = 20,
    η = K = 0.1, x_d = sin(πt/2)) and writes OUT/summary.json (metrics, published values,
    ratios, the five claims decided from the numbers), OUT/report.html (one self-contained
    page with the figures), OUT/report.md and ``OUT/figures/<case>/*.png``.

    Case ids may follow the options too: `mfsmc reproduce --cases mf-lin1-sign mf-lin2-sign`.
    """
    from mfsmc._output import preflight
    from mfsmc.reporting.report import check_request
    from mfsmc.reporting.report import reproduce as reproduce_report

    ids = check_request(_split_cases(cases) + list(case_ids) or None, t_final)
    preflight(out, force)
    with click.progressbar(length=len(ids), label="cases", file=sys.stderr, show_eta=True,
                           item_show_func=lambda c: c or "") as bar:  # fmt: skip
        summary = reproduce_report(out, ids, t_final, not no_figures, progress=lambda c: bar.update(1, c), jobs=jobs,
                                   force=force, figure_format=figure_format)  # fmt: skip
    click.echo(f"wrote {out}/report.html, report.md, summary.json: {len(summary['cases'])} cases, "
               f"{claims_line(summary['claims'])}")  # fmt: skip
    for line in summary["outside_an_order_of_magnitude"]:
        click.echo(f"  outside an order of magnitude: {line}")


FORMATS = ("npz", "csv", "parquet", "none")


@cli.command()
@click.argument("scenario", metavar="FILE.toml|CASE")
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="Write metrics.json and the trajectory (see --format) here.")  # fmt: skip
@click.option("--format", "formats", type=click.Choice(FORMATS), multiple=True, metavar="|".join(FORMATS),
              help="Trajectory files to write with --out (repeatable; default npz; none: metrics only).")  # fmt: skip
@click.option("--plot", is_flag=True, help="Also draw the figure set into OUT/figures/ (default OUT: ./mfsmc-run-ID).")
@click.option("--json", "as_json", is_flag=True, help='Print exactly one JSON object {"scenario": …, "metrics": {…}}.')
@click.option("--t-final", type=float, default=None, metavar="S", help="Override the scenario's horizon.")
@click.option("--record-every", type=click.IntRange(0), default=1, show_default=True, metavar="K",
              help="Record every K-th sample (0: none); the metrics are taken from every sample either way.")  # fmt: skip
@FORCE
@user_errors
def run(scenario: str, out: Path | None, formats: Sequence[str], plot: bool, as_json: bool, t_final: float | None,
        record_every: int, force: bool) -> None:  # fmt: skip
    """Run one scenario file, or a thesis case by id, and print its metrics.

    \b
    The file is TOML (every key: docs/guide/scenarios.md):
      [plant]       builtin = "mck-linear", params = {m = 2.0, c = 0.8, k = 2.0}
                    or function = "my_plants:drift", order = 3, gain = 1.0
      [reference]   kind = "sine" | "polynomial" | "smooth_step" and its parameters
      [controller]  law = "model_free" (lam, eta, K, switching, phi, k1, k2,
                    reaching_gain, input_gain, u_limits) | "slotine" | "tdc" | "ipid" |
                    "pid" | "computed_torque" | "constant" | "module:LawClass";
                    `mfsmc list` names every law's keys
      [simulation]  t_final, ts, substeps, settle, x0, computation_delay
    and optionally
      [sensor]      noise_std, seed, bias, quantization, delay_samples,
                    measured_up_to, estimator = "difference" | "filtered" | "levant",
                    cutoff (Hz, filtered), L (levant)
      [actuator]    limits, rate_limit, lag, feedback = "applied" | "commanded"
      [disturbance] kind = "sine" (amplitude, frequency, phase) | "step" (amplitude,
                    time) | "noise" (std, cutoff, seed) | "function" (function)
      [variation]   runs, seed, params = {m = {dist = "uniform", low, high}, …}
                    (dist: uniform | normal (mean, std) | loguniform; "gain" is b)
    A function "module:name" is imported from the scenario file's folder, then
    the current directory, then the installed packages; "path/to/file.py:name"
    names a file relative to the scenario's folder.
    With [variation] the metrics' spread over the runs is printed too.

    \b
    Many channels: [plant] order = [2, 2], function returning one value per
    channel, gain = [[…], […]] or gain_function = "module:B"; [controller] keys
    as lists (input_gain the m×m B̄); [[reference]] one table per channel;
    [[disturbance]] with channel = i. `mfsmc run two-link-arm` runs the example.
    """
    from mfsmc._output import preflight
    from mfsmc.scenarios import load_scenario_or_case

    if "none" in formats and len(formats) > 1:
        raise UserError("--format none means no trajectory file: give it alone")
    if formats and out is None:
        raise UserError("--format needs --out DIR (where to write the files)")
    if "parquet" in formats and not all(importlib.util.find_spec(m) for m in ("pandas", "pyarrow")):
        raise UserError('--format parquet needs pandas and pyarrow: pip install "mfsmc[parquet]"')
    if record_every == 0 and plot:
        raise UserError("--record-every 0 records no sample, so there is nothing to plot: drop --plot, or record "
                        "every K-th sample (--record-every K)")  # fmt: skip
    if record_every == 0 and any(f != "none" for f in formats):
        raise UserError("--record-every 0 records no sample, so a trajectory file would be empty: give --format none "
                        "(the metrics alone), or record every K-th sample (--record-every K)")  # fmt: skip
    with user_code():
        case = load_scenario_or_case(scenario)
    if out is None and plot:
        out = Path(f"mfsmc-run-{case.id}")
    if out is not None:
        preflight(out, force)  # before the run: a bad --out costs nothing
    with user_code():
        result = case.run(t_final, record_every=record_every)
        metrics = result.metrics
        variation = case.run_variation(t_final)
    spread = None if variation is None else variation.spread()
    _note_horizon(result, t_final if t_final is not None else case.t_final)
    if out is not None:
        trajectory = [f for f in formats or (("npz",) if record_every else ()) if f != "none"]
        if record_every == 0 and not formats:
            click.echo("note: --record-every 0 records no sample: wrote the metrics only", err=True)
        _write_run(case.id, result, out, plot, spread, trajectory, force)
    if as_json:
        doc: dict[str, Any] = {"scenario": case.id, "metrics": metrics,
                               "failure": None if result.failure is None else result.failure.to_dict()}  # fmt: skip
        if spread is not None:
            doc["variation"] = spread
        click.echo(json.dumps(doc, allow_nan=False))
        return
    click.echo(f"{case.id}: {case.title}")
    click.echo(_metrics_table(metrics, result.info.get("channels", 0)))
    verdict = run_verdict(result, case)
    if verdict:
        click.echo(verdict)
    if spread is not None:
        click.echo(f"variation: {spread['runs']} runs, {spread['diverged']} diverged, {spread['failed']} failed "
                   "(diverged or did not track)")  # fmt: skip
        click.echo(_spread_table(spread))
    if out is not None:
        click.echo(f"wrote {out}/")


def run_verdict(result: Any, case: Any) -> str:
    """One line for a run that failed: why it stopped, or that it did not track, and the likely causes; else ''."""
    from mfsmc.simulation.failure import likely_causes

    m = result.metrics
    if result.failure is not None:
        return f"failed: {result.failure.summary()}"
    if not m["failed"]:
        return ""
    if result.info.get("channels"):  # the channel that misses by most, against its own tolerance
        worst, tol = max(((e[0], t) for e, t in zip(m["max_abs_error"], m["tolerance"], strict=True)
                          if t is not None and e[0] is not None), key=lambda p: p[0] / p[1], default=(None, None))  # fmt: skip
    else:
        worst, tol = m["max_abs_error"][0], m["tolerance"]
    limited = _at_limits(result, case)
    hints = likely_causes(case.plant.gain, case.controller, case.ts, limited)
    line = f"failed: did not track: max |x − x_d| after settling {_num(worst)} > the tolerance {_num(tol)}"
    return line + (f" (likely: {'; '.join(hints)})" if hints else "")


def _num(value: Any) -> str:
    return "–" if value is None else f"{value:.4g}"


def _at_limits(result: Any, case: Any) -> bool:
    """Whether the applied input sat at the actuator's limits on a tenth of the recorded samples or more."""
    limits = getattr(case.actuator, "limits", None)
    if limits is None or len(result.u) == 0:
        return False
    import numpy as np

    lo, hi = limits
    at = np.count_nonzero((result.u <= lo + 1e-12 * abs(lo)) | (result.u >= hi - 1e-12 * abs(hi)))
    return bool(at >= 0.1 * result.u.size)


def _note_horizon(result: Any, t_final: float) -> None:
    """Say so when the last sample falls short of the horizon asked for (t_final not a multiple of ts)."""
    t_end = result.info["t_end"]
    if t_final - t_end > 1e-9 * max(1.0, t_final):
        click.echo(f"note: the run ends at t = {t_end:g} s, the last sample at or before t_final = {t_final:g} s "
                   f"(ts = {result.ts:g} s)", err=True)  # fmt: skip


def _write_run(case_id: str, result: Any, out: Path, plot: bool, spread: dict[str, Any] | None,
               formats: Sequence[str], force: bool) -> None:  # fmt: skip
    from mfsmc._output import output_directory
    from mfsmc.reporting.figures import write_figures

    writers = {"npz": result.to_npz, "csv": result.to_csv, "parquet": result.to_parquet}
    with output_directory(out, force) as tmp:
        for fmt in formats:
            writers[fmt](tmp / f"run.{fmt}")
        (tmp / "metrics.json").write_text(json.dumps(result.metrics, indent=2, allow_nan=False) + "\n")
        if spread is not None:
            (tmp / "variation.json").write_text(json.dumps(spread, indent=2, allow_nan=False) + "\n")
        if plot:
            for i, one in enumerate(getattr(result, "channels", (result,)), start=1):  # a figure set per channel
                name = case_id if one is result else f"{case_id}, channel {i}"
                list(write_figures(one, name, tmp / ("figures" if one is result else f"figures-channel-{i}")))


def _metrics_table(m: dict[str, Any], channels: int = 0) -> str:
    """The metrics one per line; a run of many channels has one entry per channel, shown as ``1: … | 2: …``."""

    def fmt(v: Any) -> str:
        if isinstance(v, list):
            return "  ".join(fmt(x) for x in v)
        if isinstance(v, float):
            return f"{v:.4g}"
        return "–" if v is None else str(v)

    def per_channel(k: str, v: Any) -> str:
        if channels and isinstance(v, list) and len(v) == channels:
            return " | ".join(f"{i}: {fmt(x)}" for i, x in enumerate(v, start=1))
        return fmt(v)

    width = max(len(k) for k in m)
    return "\n".join(f"  {k:<{width}}  {per_channel(k, v)}" for k, v in m.items())


def _spread_table(spread: dict[str, Any]) -> str:
    lines = [f"  {'metric':<24} {'mean':>11} {'std':>11} {'p5':>11} {'p95':>11} {'max':>11}"]
    def rows(name: str, value: Any) -> None:
        if isinstance(value, list):  # per order, or per channel and order: name[i][j]
            for j, entry in enumerate(value):
                rows(f"{name}[{j}]", entry)
        elif isinstance(value, dict):
            lines.append(f"  {name:<24} " + " ".join(f"{value[c]:>11.4g}" for c in ("mean", "std", "p5", "p95", "max")))

    for key, value in spread.items():
        rows(key, value)
    return "\n".join(lines)


@cli.command()
@click.argument("name", type=click.Choice(["gain", "noise", "sampling", "delay", "saturation", "float32"]))
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="Directory for study.json and the figures (default ./mfsmc-studies/NAME).")  # fmt: skip
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object {study, finding, data} on stdout.")
@click.option("--quick", is_flag=True, help="Fewer points over shorter runs: a smoke check, not the study.")
@FIGURE_FORMAT
@FORCE
@user_errors
def study(name: str, out: Path | None, as_json: bool, quick: bool, figure_format: str, force: bool) -> None:
    """Run one study of where the law breaks, on the thesis's mf-lin2 case.

    \b
    gain        tracking error and TV(u) against b/b̄, through the TDE limit at 2
    noise       against the noise σ on ẋ, with ẍ estimated by each estimator
    sampling    against the sample period Ts, with the log–log slope
    delay       with and without one sample of computation delay
    saturation  actuator limits, with the applied or the commanded input fed back
    float32     the law in float32 (its exported C, as on a Cortex-M4F): the thesis's cases, the arm, where it breaks

    Writes OUT/study.json and ``OUT/*.png`` and prints the study's finding in one line.
    """
    from mfsmc._output import preflight
    from mfsmc.studies import run_study, write_study

    target = out if out is not None else Path("mfsmc-studies") / name
    preflight(target, force)
    result = run_study(name, quick=quick)
    write_study(result, target, force, figure_format)
    if as_json:
        click.echo(json.dumps(result.as_dict(), allow_nan=False))
    else:
        click.echo(f"{name}: {result.finding}")
        click.echo(f"wrote {target}/")


DASK_TIMEOUT_S = 10  # how long `--dask ADDRESS` waits for the scheduler to answer


@cli.command()
@click.argument("suite_file", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), default=Path("mfsmc-league"), show_default=True,
              help="Output directory: league.json, report.md, report.html, figures/.")  # fmt: skip
@click.option("--json", "as_json", is_flag=True, help="Print league.json's ranking and tuned gains on stdout too.")
@click.option("--quick", is_flag=True, help="Short horizons, a small tuning budget, few draws: a check that it all runs.")
@click.option("--jobs", type=click.IntRange(1, 256), default=None, metavar="N",
              help="Worker processes (default: one per core, at most 2).")
@click.option("--dask-local", type=click.IntRange(1, 256), default=None, metavar="N",
              help="Run the plant × law pairs on a distributed.LocalCluster of N worker processes on loopback.")  # fmt: skip
@click.option("--dask", "dask_address", default=None, metavar="ADDRESS",
              help="Run the plant × law pairs on a running Dask scheduler (e.g. tcp://host:8786).")
@FORCE
@user_errors
def compare(suite_file: Path | None, out: Path, as_json: bool, quick: bool, jobs: int | None, dask_local: int | None,
            dask_address: str | None, force: bool) -> None:  # fmt: skip
    """Rank the model-free law against the laws you would otherwise pick, tuned alike.

    \b
    Every law family (the model-free SMC, its switching chosen per plant; TDC; the
    intelligent PID; PID and PID with feed-forward, gains from poles; computed torque)
    is tuned on each nominal plant with the same budget and cost, over ranges relative
    to the plant's scales, under realistic sensing; then run on what it was not tuned on:
    parameter and input-gain variation, disturbances, binding limits, an actuator lag,
    another reference, and ideal sensing. SUITE_FILE adds plants, laws and conditions to
    the default suite, or with include_default = false is the whole suite (its keys:
    docs/guide/league.md).
    """
    from mfsmc.league import compare as run_league
    from mfsmc.league import load_suite
    from mfsmc.league.report import tasks

    if sum(v is not None for v in (jobs, dask_local, dask_address)) > 1:
        raise UserError("give one of --jobs, --dask-local or --dask")
    suite = load_suite(suite_file, quick_run=quick)
    pairs = len(tasks(suite))
    with click.progressbar(length=pairs, label="plant × law", file=sys.stderr, show_eta=True,
                           item_show_func=lambda c: c or "") as bar:  # fmt: skip
        def progress(what: str) -> None:
            bar.update(1, what)

        if dask_local is not None or dask_address is not None:
            try:
                from distributed import Client, LocalCluster
            except ImportError:
                raise UserError(f'{"--dask" if dask_address else "--dask-local"} needs Dask: pip install "mfsmc[dask]"') from None
            from mfsmc._output import preflight

            preflight(out, force)
            with contextlib.ExitStack() as stack:
                if dask_address is not None:
                    try:
                        client = stack.enter_context(Client(dask_address, timeout=DASK_TIMEOUT_S))
                    except (OSError, TimeoutError) as err:
                        raise UserError(f"--dask: no Dask scheduler answered at {dask_address!r} ({err})") from None
                else:
                    cluster = stack.enter_context(LocalCluster(n_workers=dask_local, threads_per_worker=1, processes=True,
                                                               host="127.0.0.1", dashboard_address=None))  # fmt: skip
                    client = stack.enter_context(Client(cluster))
                doc = run_league(suite, out, pool=client.get_executor(), force=force, progress=progress)
        else:
            from mfsmc._processes import default_jobs

            doc = run_league(suite, out, jobs=default_jobs() if jobs is None else jobs, force=force, progress=progress)
    if as_json:
        tuned = {f"{r['plant']}/{r['law']}": r["tuned"]["gains"] for r in doc["results"] if "skipped" not in r}
        click.echo(json.dumps({"ranking": doc["ranking"]["overall"], "tuned": tuned, "wall_s": doc["wall_s"]},
                              allow_nan=False))  # fmt: skip
        return
    click.echo(f"league: {len(suite.families)} law families on {len(suite.plants)} plants in {doc['wall_s']:.0f} s")
    for i, e in enumerate(doc["ranking"]["overall"], start=1):
        ratio = "–" if e["mean_log_ratio"] is None else f"{e['mean_log_ratio']:.2f} ± {e['spread']:.2f}"
        click.echo(f"  {i}. {e['law']:<18} log10 ratio to best {ratio}, mean place {e['mean_place']:.2f} "
                   f"over {e['ran_in']} tables")  # fmt: skip
    click.echo(f"wrote {out}/")


@cli.command()
@click.argument("sweep_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="Output directory: checkpoints, sweep.nc, boundary_map.png (default ./mfsmc-sweep-NAME).")  # fmt: skip
@click.option("--jobs", type=click.IntRange(1, 256), default=1, show_default=True, help="Worker processes.")
@click.option("--dask-local", type=click.IntRange(1, 256), default=None, metavar="N",
              help="Run the chunks on a distributed.LocalCluster of N worker processes on loopback.")  # fmt: skip
@click.option("--dask", "dask_address", default=None, metavar="ADDRESS",
              help="Run the chunks on the Dask scheduler at ADDRESS (e.g. tcp://scheduler-host:8786).")  # fmt: skip
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object {cells, diverged, wall_s, throughput, …} on stdout.")  # fmt: skip
@click.option("--restart", is_flag=True,
              help="Discard checkpoints computed with other values or code (else such checkpoints stop the run).")  # fmt: skip
@FIGURE_FORMAT
@FORCE
@user_errors
def sweep(sweep_file: Path, out: Path | None, jobs: int, dask_local: int | None, dask_address: str | None,
          as_json: bool, restart: bool, figure_format: str, force: bool) -> None:  # fmt: skip
    """Run a parameter sweep and map where the loop breaks.

    SWEEP_FILE is a sweep file, or a shipped sweep: gain-ts (b/b̄ against Ts) or lam-k
    (λ against K).

    \b
    The sweep file is TOML:
      scenario = "base.toml"             a scenario file (relative to the sweep file) or a thesis case id
      [axes]                             any scenario key, dotted
      "controller.lam" = [5.0, 10.0, 20.0]
      "plant.gain" = {start = 0.1, stop = 3.0, num = 30}      (log = true: geometric)
      [sampling]                         optional: method = "grid" | "random" | "latin_hypercube",
                                         samples = N, seed = 0
      [run]                              optional: chunk = 16 (cells per checkpoint)

    Each chunk of cells is checkpointed in OUT/chunks/ as it finishes: run the same command
    again after an interruption and it continues where it stopped; once complete it does
    nothing and says so. Checkpoints are kept only while the scenario, the axes, the code of
    the functions it imports and mfsmc itself are unchanged: after an edit the run stops and
    says what changed (--restart recomputes). OUT/sweep.nc holds one variable per metric, one dimension per axis.
    With --dask-local N or --dask ADDRESS the chunks are Dask tasks (the dask extra), with
    the same checkpoints.
    """
    from mfsmc.sweeps import load_sweep, run_sweep, run_sweep_on_dask, shipped_sweep
    from mfsmc.sweeps.runner import prepare

    if not sweep_file.exists() and shipped_sweep(str(sweep_file)) is not None:
        sweep_file = shipped_sweep(str(sweep_file))  # type: ignore[assignment]
    if dask_local is not None and dask_address is not None:
        raise UserError("give --dask-local or --dask, not both")
    with user_code():
        spec = load_sweep(sweep_file)
    target = out if out is not None else Path(f"mfsmc-sweep-{sweep_file.stem}")
    prepare(spec, target, force, restart)  # a directory it may not use, or stale checkpoints: said before any work
    with click.progressbar(length=spec.cells, label="cells", file=sys.stderr, show_eta=True) as bar, user_code():
        if dask_local is not None or dask_address is not None:
            outcome = run_sweep_on_dask(spec, target, dask_address, dask_local, progress=bar.update, force=force,
                                        restart=restart, figure_format=figure_format)  # fmt: skip
        else:
            outcome = run_sweep(spec, target, jobs=jobs, progress=bar.update, force=force, restart=restart,
                                figure_format=figure_format)  # fmt: skip
    if as_json:
        click.echo(json.dumps(outcome.as_dict(), allow_nan=False))
    elif outcome.already_done:
        click.echo(f"{target}: complete, nothing to do ({outcome.cells} cells, {outcome.diverged} diverged, "
                   f"{outcome.failed} failed)")
    else:
        click.echo(f"{target}: {outcome.cells} cells, {outcome.diverged} diverged, {outcome.failed} failed (diverged or "
                   f"did not track); {outcome.computed_chunks} chunks "
                   f"in {outcome.wall_s:.1f} s, {outcome.throughput / 1e6:.1f} M trajectory-steps/s")  # fmt: skip


@cli.command(name="export-c")
@click.argument("scenario", metavar="FILE.toml|CASE")
@click.option("--out", type=click.Path(path_type=Path), required=True, help="The directory to write NAME.h and NAME.c into.")
@click.option("--name", default="mfsmc_controller", show_default=True,
              help="A C identifier: the files, the type NAME_t and the functions NAME_init, NAME_step.")  # fmt: skip
@click.option("--float", "single", is_flag=True, help="A float build, for processors without a double-precision unit.")
@click.option("--target", default=None, metavar="host|cortex-m4f|cortex-m7",
              help="The processor: its precision (float on a Cortex-M4F) and a Makefile fragment NAME.mk with its flags.")  # fmt: skip
@FORCE
@user_errors
def export_c(scenario: str, out: Path, name: str, single: bool, target: str | None, force: bool) -> None:
    """Write the scenario's law as C99, with its gains and sample time as constants.

    \b
    NAME_t c; NAME_init(&c);                 the memory, in a struct you own
    every Ts: NAME_step(&c, meas, ref, u);   meas, ref: (x_i, …, x_i^(n_i)) per channel

    No dynamic memory, no mutable globals; the step computes what the Python
    law's step computes (to 1e-12 in double). The sensor, actuator and plant
    of the scenario stay behind: the C is the law alone.
    """
    from mfsmc.deploy import export_c as write_c
    from mfsmc.deploy.c import target_real
    from mfsmc.scenarios import load_scenario_or_case

    real = target_real(target or "host", "float" if single else None)  # an unknown target: refused before any work
    case = load_scenario_or_case(scenario)
    source = Path(scenario).name if Path(scenario).suffix == ".toml" else case.id
    paths = write_c(case.controller, out, case.ts, name=name, real=real, target=target, source=source, force=force)
    click.echo(f"wrote {', '.join(map(str, paths[:-1]))} and {paths[-1]} ({real}; {case.controller!r}, Ts = {case.ts:g} s)")


@cli.command()
@click.option("--vehicles", multiple=True, metavar="NAME[,NAME…]",
              help="crazyflie and/or hummingbird (repeat, separate with commas, or list after the option); default both.")  # fmt: skip
@click.argument("more_vehicles", nargs=-1, metavar="[VEHICLE]...")
@click.option("--controllers", multiple=True, metavar="NAME[,NAME…]",
              help="Of model_free, se3, se3_rotorpy, px4, indi, tdc; default all but tdc.")  # fmt: skip
@click.option("--trajectories", multiple=True, metavar="NAME[,NAME…]",
              help="Of hover_step, circle, lissajous, minsnap; default all.")  # fmt: skip
@click.option("--conditions", multiple=True, metavar="NAME[,NAME…]",
              help="Of calm, gusts, rotorpy_gusts, heavy, tau_half, tau_double, k_eta_plus, k_eta_minus, inertia_plus, "
                   "inertia_minus, com_offset, rate_250, rate_500; default the matrix of the guide.")  # fmt: skip
@click.option("--seeds", default="20", show_default=True, metavar="N", help="Seeds per cell (noise, gusts, start offset).")
@click.option("--budget", default="96", show_default=True, metavar="N", help="Gain sets each controller is tuned with.")
@click.option("--t-final", default=None, metavar="S", help="Seconds of flight (default 30; 10 with --quick).")
@click.option("--noise", default="1", show_default=True, metavar="X",
              help="RotorPy's motion-capture noise times X (0: ideal sensing).")  # fmt: skip
@click.option("--tau-hat", default=None, metavar="S",
              help="Every controller's estimate of the rotors' time constant (s); default the vehicle's, times the "
                   "condition's τ̂/τ_m.")  # fmt: skip
@click.option("--telemetry", default=None, metavar="SIGMA,QUANTUM,RATE",
              help="The controllers with a rotor model read rotor-speed telemetry instead: noise (rad/s), quantum "
                   "(rad/s), report rate (Hz, at most the control rate).")  # fmt: skip
@click.option("--quick", is_flag=True, help="The circle calm and in gusts, 3 seeds, 10 s, budget 24: a check that it all flies.")
@click.option("--rotorpy", "in_rotorpy", is_flag=True,
              help="Also fly the circle in gusts (seed 0, each controller, each vehicle) in RotorPy itself, beside the "
                   "compiled flights (minutes).")  # fmt: skip
@click.option("--out", type=click.Path(path_type=Path), default=Path("mfsmc-uas"), show_default=True,
              help="Where report.html, report.md, uas.json and the figures go.")  # fmt: skip
@click.option("--json", "as_json", is_flag=True, help="Print uas.json's cells and tuning on stdout.")
@JOBS
@FIGURE_FORMAT
@FORCE
@user_errors
def uas(vehicles: Sequence[str], more_vehicles: Sequence[str], controllers: Sequence[str], trajectories: Sequence[str],
        conditions: Sequence[str], seeds: str, budget: str, t_final: str | None, noise: str, tau_hat: str | None,
        telemetry: str | None, quick: bool, in_rotorpy: bool, out: Path, as_json: bool, jobs: int | None,
        figure_format: str, force: bool) -> None:  # fmt: skip
    """The model-free cascade against SE3Control (tuned, and RotorPy's), a PX4-style cascade and INDI.

    Every controller is told the nominal vehicle, measures it through RotorPy's motion-capture noise
    and no rotor speeds, and is tuned with the same budget on the same cost; each cell flies 20
    seeds of 30 s on the compiled vehicle. Needs the uas extra: pip install "mfsmc[uas]".
    """
    import time

    from mfsmc import __version__
    from mfsmc._output import output_directory, preflight
    from mfsmc._processes import default_jobs
    from mfsmc.uas.bench import fly_setting, rotorpy_agreement, run_matrix, settings
    from mfsmc.uas.control import DEFAULT, controller
    from mfsmc.uas.report import summary, write_report
    from mfsmc.uas.scenario import CONDITIONS, TRAJECTORIES, Options
    from mfsmc.uas.sensing import Telemetry

    n_seeds = _count("--seeds", "3" if quick and seeds == "20" else seeds, 1, 1000)
    n_budget = _count("--budget", "24" if quick and budget == "96" else budget, 2, 10_000)
    seconds = _number("--t-final", t_final if t_final is not None else ("10" if quick else "30"))
    if not 3.0 <= seconds <= 600.0:
        raise UserError(f"--t-final must be 3 to 600 s, got {seconds:g}")
    telemetry_ = None
    if telemetry is not None:
        parts = telemetry.split(",")
        if len(parts) != 3:
            raise UserError(f"--telemetry must be SIGMA,QUANTUM,RATE, got {telemetry!r}")
        telemetry_ = Telemetry(*(_number("--telemetry", v) for v in parts))
    options = Options(_number("--noise", noise), telemetry_, None if tau_hat is None else _number("--tau-hat", tau_hat))
    names = _split_cases(controllers) or list(DEFAULT)
    chosen = settings(_split_cases(vehicles) + list(more_vehicles) or ("crazyflie", "hummingbird"),
                      _split_cases(trajectories) or TRAJECTORIES, _split_cases(conditions) or None, quick)  # fmt: skip
    for name in names:
        controller(name)
    if telemetry_ is not None:
        for condition in {s.condition for s in chosen}:
            telemetry_.every(CONDITIONS[condition].rate)
    preflight(out, force)
    start = time.perf_counter()
    total = len(chosen) * len(names) * n_seeds
    with click.progressbar(length=total, label="flights", file=sys.stderr, show_eta=True) as bar:
        runs, tuned = run_matrix(chosen, names, range(n_seeds), n_budget, seconds, options, jobs or default_jobs(),
                                 progress=lambda stage, done: bar.update(done) if stage == "fly" else None)  # fmt: skip
    wall = time.perf_counter() - start
    meta = {"mfsmc": __version__, "flights": len(runs), "t_final": seconds, "seeds": n_seeds, "budget": n_budget,
            "wall_s": wall, "noise": options.noise, "tau_hat": options.tau_hat,
            "telemetry": None if telemetry_ is None else telemetry.split(",")}  # fmt: skip
    gains = {(t.controller, t.vehicle): t.gains for t in tuned}
    doc = summary(runs, tuned, meta, rotorpy_agreement(gains, names, seconds, options) if in_rotorpy else None)
    figure_settings = [s for s in chosen if (s.trajectory, s.condition) in {("circle", "gusts"), ("lissajous", "heavy")}]
    flights = {s: {c: fly_setting(s, c, gains[(c, s.vehicle)], [0], seconds, options, keep=True)[0] for c in names}
               for s in figure_settings[:4]}  # fmt: skip
    with output_directory(out, force) as stage:
        write_report(doc, flights, stage, figure_format)
    if as_json:
        click.echo(json.dumps({"meta": doc["meta"], "tuning": doc["tuning"], "cells": doc["cells"]}, allow_nan=False))
        return
    failed = sum(r.metrics["failed"] for r in runs)
    click.echo(f"wrote {out}/report.html, report.md, uas.json: {len(runs)} flights in {wall:.0f} s, {failed} failed")


def _count(option: str, text: str, lo: int, hi: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise UserError(f"{option} must be a whole number from {lo} to {hi}, got {text!r}") from None
    if not lo <= value <= hi:
        raise UserError(f"{option} must be a whole number from {lo} to {hi}, got {value}")
    return value


def _number(option: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"{option} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise UserError(f"{option} must be a finite number, got {text!r}")
    return value


@cli.command()
@click.argument("scenario", metavar="SCENARIO.toml|CASE")
@click.option("--law", type=click.Choice(["model_free", "tdc", "ipid", "pid"]), default=None,
              help="The law to tune (default the scenario's own).")  # fmt: skip
@click.option("--budget", type=click.IntRange(4, 10_000), default=64, show_default=True, metavar="N",
              help="Runs of the scenario: half a seeded Latin hypercube, half Nelder-Mead.")  # fmt: skip
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--out", type=click.Path(path_type=Path), default=Path("mfsmc-tune"), show_default=True,
              help="Where tuned.toml, tune.json and the before-and-after figure go.")  # fmt: skip
@click.option("--json", "as_json", is_flag=True, help="Print tune.json's object on stdout.")
@FIGURE_FORMAT
@FORCE
@user_errors
def tune(scenario: str, law: str | None, budget: int, seed: int, out: Path, as_json: bool, figure_format: str,
         force: bool) -> None:  # fmt: skip
    """Tune a scenario's law on the scenario as it runs, and write the tuned scenario file.

    The cost is the league's: the IAE of the position error after settle + 1e-4 times the total
    variation of u. The gains searched and their ranges are the league's; the scenario's other
    controller keys stay. Prints how much the tuned law gains over the scenario's own.
    """
    from mfsmc._output import output_directory, preflight
    from mfsmc.scenarios import load_scenario_or_case
    from mfsmc.tuning.scenario import tune_scenario
    from mfsmc.tuning.search import per_channel

    case = load_scenario_or_case(scenario)
    preflight(out, force)
    result = tune_scenario(case, law, budget, seed)
    with output_directory(out, force) as stage:
        result.write(stage, figure_format, out)
    if as_json:
        click.echo(json.dumps(result.summary(), allow_nan=False))
        return
    before, after = result.before.metrics, result.after.metrics

    def worst(m: dict[str, Any]) -> str:  # the worst channel's
        return "diverged" if m["diverged"] else f"{max(per_channel(m['max_abs_error'], 0) or [math.nan]):.3g}"

    gain = "no better than the scenario's own law" if result.improvement <= 1 else f"{result.improvement:.3g}x lower"
    click.echo(f"{result.law} on {case.id}: cost {result.before.cost:.4g} -> {result.after.cost:.4g} ({gain}); "
               f"max |x - x_d| {worst(before)} -> {worst(after)}; wrote {out}/tuned.toml, tune.json, "
               f"before-after.{figure_format}")  # fmt: skip


def _geometric(option: str, text: str) -> list[float]:
    """``LO:HI:N`` as N geometrically spaced values from LO to HI (or one value)."""
    parts = text.split(":")
    try:
        if len(parts) == 1:
            return [float(parts[0])]
        if len(parts) == 3:
            lo, hi, count = float(parts[0]), float(parts[1]), int(parts[2])
            if 0 < lo < hi < math.inf and 2 <= count <= 200:
                import numpy as np

                return [float(v) for v in np.geomspace(lo, hi, count)]  # as the library's defaults are spaced
    except ValueError:
        pass
    raise UserError(f"{option} must be a value or LO:HI:N with 0 < LO < HI and 2 <= N <= 200, got {text!r}")


def _values(option: str, text: str) -> list[float]:
    """``LO:HI:N`` (:func:`_geometric`) or a comma-separated list of numbers."""
    if ":" in text:
        return _geometric(option, text)
    return [_number(option, v) for v in text.split(",")]


@cli.command(name="uas-map")
@click.option("--vehicle", default="crazyflie", show_default=True, help="crazyflie or hummingbird.")
@click.option("--trajectories", multiple=True, metavar="NAME[,NAME…]", help="Default hover_step,circle.")
@click.option("--controllers", multiple=True, metavar="NAME[,NAME…]", help="Default model_free,indi,se3.")
@click.option("--tau-m", default=None, metavar="LO:HI:N|A,B,…",
              help="The rotors' true time constants (s), geometrically spaced or listed; the vehicle's own is added "
                   "(default 0.005,0.01,0.02,0.036,0.05,0.072,0.1,0.14,0.2).")  # fmt: skip
@click.option("--tau-ratio", default=None, metavar="LO:HI:N|A,B,…",
              help="τ̂/τ_m, the controller's rotor time constant over the true one (default 0.25,0.5,0.71,1,1.41,2,4).")
@click.option("--bbar-scale", default="1", show_default=True, metavar="A,B,…|LO:HI:N",
              help="b̄/b: every controller is told a mass and inertia 1/b̄-scale times the vehicle's.")  # fmt: skip
@click.option("--seeds", default="3", show_default=True, metavar="N", help="Seeds per cell.")
@click.option("--budget", default="96", show_default=True, metavar="N",
              help="Gain sets each controller is tuned with first, on the vehicle as built (as `mfsmc uas` tunes).")  # fmt: skip
@click.option("--t-final", default="10", show_default=True, metavar="S")
@JOBS
@click.option("--out", type=click.Path(path_type=Path), default=Path("mfsmc-uas-map"), show_default=True,
              help="Where lag_map.nc, lag_map.json and the figure go.")  # fmt: skip
@click.option("--json", "as_json", is_flag=True, help='Print one JSON object {"vehicle", "nominal_tau_m", "cells"} on stdout.')
@FIGURE_FORMAT
@FORCE
@user_errors
def uas_map(vehicle: str, trajectories: Sequence[str], controllers: Sequence[str], tau_m: str | None, tau_ratio: str | None,
            bbar_scale: str, seeds: str,
            budget: str, t_final: str, jobs: int | None, out: Path, as_json: bool, figure_format: str, force: bool) -> None:  # fmt: skip
    """Where each controller breaks as the rotors lag: the true τ_m against the controller's τ̂/τ_m.

    Each controller is tuned on the vehicle as built, then every cell flies it with rotors of time
    constant τ_m and a belief τ̂ = ratio × τ_m, under motion-capture noise in gusts, once per seed. A
    cell fails when a seed crashes or misses 0.1 m RMS. Needs the uas extra.
    """
    from mfsmc._output import output_directory, preflight
    from mfsmc._processes import default_jobs
    from mfsmc.uas.control import controller
    from mfsmc.uas.lag_map import CONTROLLERS, TAU_M, TAU_RATIO, check, lag_map, rows, write_lag_map
    from mfsmc.uas.tune import tune

    names = _split_cases(controllers) or list(CONTROLLERS)
    taus = list(TAU_M) if tau_m is None else _values("--tau-m", tau_m)
    ratios = list(TAU_RATIO) if tau_ratio is None else _values("--tau-ratio", tau_ratio)
    n_seeds, n_budget = _count("--seeds", seeds, 1, 100), _count("--budget", budget, 2, 10_000)
    seconds = _number("--t-final", t_final)
    paths = _split_cases(trajectories) or ["hover_step", "circle"]
    scales = _values("--bbar-scale", bbar_scale)
    check(vehicle, paths, taus, ratios, names, n_seeds, seconds, scales)
    preflight(out, force)
    gains = {name: tune(controller(name), vehicle, n_budget).gains for name in names}
    ds = lag_map(vehicle, gains, paths, taus, ratios, names, n_seeds, seconds, jobs or default_jobs(), scales)
    with output_directory(out, force) as stage:
        write_lag_map(ds, stage, figure_format)
    if as_json:
        click.echo(json.dumps(rows(ds), allow_nan=False))
        return
    failed = int(ds["failed"].sum())
    click.echo(f"wrote {out}/lag_map.{figure_format}, lag_map.nc, lag_map.json: {ds['failed'].size} cells, {failed} failed")


@cli.command(name="list")
def list_() -> None:
    """List the shipped thesis cases, the built-in plants and the registered laws."""
    from mfsmc.controllers import LAWS
    from mfsmc.plants.builtin import BUILTIN_PLANTS
    from mfsmc.scenarios import thesis_case, thesis_case_ids

    click.echo("Thesis cases (mfsmc reproduce --cases ID):")
    for case_id in thesis_case_ids():
        case = thesis_case(case_id)
        pub = case.published
        click.echo(f"  {case_id:<16} {case.title}" + (f"  [thesis figs {pub.figures}, {pub.law}]" if pub else ""))
    click.echo("\nBuilt-in plants ([plant] builtin = ID, params = {…}):")
    for plant in BUILTIN_PLANTS.values():
        params = ", ".join(f"{k} = {v:g}" for k, v in plant.defaults.items())
        order = ", ".join(map(str, plant.order)) if isinstance(plant.order, tuple) else str(plant.order)
        click.echo(f"  {plant.id:<22} order {order:<5} {plant.equation:<42} {params}")
    click.echo("\nLaws ([controller] law = NAME, or law = \"module:LawClass\" for your own):")
    width = max(len(kind.name) for kind in LAWS.values())
    for kind in LAWS.values():
        keys = ", ".join(k for k in kind.table.model_fields if k != "law") if kind.table is not None else ""
        click.echo(f"  {kind.name:<{width}} {kind.description}" + (f"  [{keys}]" if keys else ""))


@cli.command()
@click.option("--repeats", type=click.IntRange(1, 100), default=7, show_default=True, help="Runs per figure; the best is kept.")
@click.option("--python-steps", type=click.IntRange(100, 1_000_000), default=20_000, show_default=True,
              help="Steps of the pure-Python run (slow: the figure is per step).")  # fmt: skip
@click.option("--no-c", is_flag=True, help="Skip building and timing the C yardstick.")
@click.option("--cc", default=None, metavar="COMPILER", help="C compiler for the yardstick (default gcc, else cc).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of the table.")
@click.option("--no-first-run", is_flag=True,
              help="Skip timing a fresh install's first `mfsmc reproduce` against the next (two pairs of runs, about a minute).")
@click.option("--sweep", "sweep_cells", type=click.IntRange(1, 1_000_000), default=None, metavar="CELLS",
              help="Instead: the batched sweep loop on CELLS cells × 300,000 steps (1024 is the reference case), "
                   "and the same work in C, built with mfsmc's arithmetic and with fused multiply-adds.")  # fmt: skip
@click.option("--cores", is_flag=True,
              help="Instead: each exported law on an emulated Cortex-M4F (float) and Cortex-M7 (double): instructions per "
                   "step, flash and RAM (needs gcc-arm-none-eabi, libnewlib-arm-none-eabi and qemu-system-arm).")  # fmt: skip
@user_errors
def bench(repeats: int, python_steps: int, no_c: bool, cc: str | None, as_json: bool, no_first_run: bool,
          sweep_cells: int | None, cores: bool) -> None:  # fmt: skip
    """Time the mf-lin2-sign case: 300,000 steps, every signal recorded.

    Prints ns per step for mfsmc.simulate (compiled, plant written as a plain Python
    function; on the loop specialised to the drift, and on the first-tier loop a new
    drift starts on), for the same loop in pure Python, and for the same algorithm as a C loop
    built with gcc -O2 on this machine, writing into new output arrays (as a simulator
    returning its results must) and into reused ones. The first call, which compiles or
    loads the loop from the disk cache, is reported apart; so are the compile of a new
    drift (on either loop) and a fresh install's first `mfsmc reproduce` against the next.
    """
    from mfsmc.bench import benchmark, c_compiler, format_report, format_sweep_report

    if cores:
        from mfsmc.deploy.emulated import cost_table, format_cost_table, missing

        absent = missing("cortex-m4f") or missing("cortex-m7")
        if absent:
            raise UserError(f"bench --cores {absent}")
        rows = cost_table()
        click.echo(json.dumps(rows) if as_json else format_cost_table(rows))
        return
    if not no_c:
        c_compiler(cc)  # a compiler that is not there is said now, not after the timing runs
    if sweep_cells is not None:
        from mfsmc._processes import last_error_line, run_child

        command = [sys.executable, "-m", "mfsmc.bench.sweep", str(sweep_cells), *(["--no-c"] if no_c else []),
                   *(["--cc", cc] if cc else [])]  # fmt: skip
        done = run_child(command)
        if done.returncode != 0:
            raise UserError(f"the sweep benchmark failed: {last_error_line(done)}")
        figures = json.loads(done.stdout.strip().splitlines()[-1])
        if as_json:
            click.echo(json.dumps(figures))
        else:
            click.echo(format_sweep_report(figures))
        return
    report = benchmark(repeats=repeats, python_steps=python_steps, c=not no_c, compiler=cc, reproduce=not no_first_run)
    click.echo(json.dumps(report.as_dict()) if as_json else format_report(report))


def _terminate(signum: int, frame: Any) -> None:
    """SIGTERM and SIGHUP end the command as Ctrl-C does: clean-up runs, nothing half-written stays."""
    raise KeyboardInterrupt


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int, file: Any = None,
                  line: str | None = None) -> None:  # fmt: skip
    """A warning on the command line is one line, as an error is."""
    click.echo(f"mfsmc: warning: {message}", err=True)


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point of the ``mfsmc`` console script: errors in the arguments are one line, exit 2."""
    warnings.showwarning = _show_warning
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is not None and threading.current_thread() is threading.main_thread():
            signal.signal(sig, _terminate)
    try:
        cli.main(args=list(argv) if argv is not None else sys.argv[1:], prog_name="mfsmc", standalone_mode=False)
    except click.exceptions.NoArgsIsHelpError as err:  # `mfsmc` alone: the help, as usual
        click.echo(err.ctx.get_help() if err.ctx else str(err))
        sys.exit(2)
    except click.UsageError as err:
        hint = f" (see `{err.ctx.command_path} --help`)" if err.ctx else ""
        click.echo(f"mfsmc: error: {err.format_message()}{hint}", err=True)
        sys.exit(2)
    except click.ClickException as err:
        err.show()
        sys.exit(err.exit_code)
    except click.exceptions.Abort:
        click.echo("mfsmc: aborted", err=True)
        sys.exit(130)
    except click.exceptions.Exit as err:
        sys.exit(err.exit_code)
