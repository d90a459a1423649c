"""The league: the laws a control engineer would pick, tuned alike and ranked on what they were not tuned on."""

from mfsmc.league.report import compare, league, write_league
from mfsmc.league.run import load_suite
from mfsmc.league.suite import Suite, SuiteError

__all__ = ["Suite", "SuiteError", "compare", "league", "load_suite", "write_league"]
