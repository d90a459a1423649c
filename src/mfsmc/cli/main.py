"""``mfsmc`` subcommands."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

import click

from mfsmc import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="mfsmc")
def cli() -> None:
    """The model-free sliding mode controller: simulate it, benchmark it, reproduce the thesis."""


@cli.command()
@click.option("--repeats", type=click.IntRange(1, 100), default=7, show_default=True, help="Runs per figure; the best is kept.")
@click.option(
    "--python-steps",
    type=click.IntRange(100, 1_000_000),
    default=20_000,
    show_default=True,
    help="Steps of the pure-Python run (slow: the figure is per step).",
)
@click.option("--no-c", is_flag=True, help="Skip building and timing the C yardstick.")
@click.option("--cc", default=None, metavar="COMPILER", help="C compiler for the yardstick (default gcc, else cc).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of the table.")
def bench(repeats: int, python_steps: int, no_c: bool, cc: str | None, as_json: bool) -> None:
    """Time the mf-lin2-sign case: 300,000 steps, every signal recorded.

    Prints ns per step for mfsmc.simulate (compiled, plant written as a plain
    Python function), for the same loop in pure Python, and for the same
    algorithm as a C loop built with gcc -O2 on this machine, both writing
    into new output arrays (as a simulator returning its results must) and
    into reused ones. The first call, which compiles or loads the loop from
    the disk cache, is reported apart.
    """
    from mfsmc.bench import benchmark, format_report

    report = benchmark(repeats=repeats, python_steps=python_steps, c=not no_c, compiler=cc)
    click.echo(json.dumps(report.as_dict()) if as_json else format_report(report))


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point of the ``mfsmc`` console script."""
    cli.main(args=list(argv) if argv is not None else sys.argv[1:], prog_name="mfsmc")
