"""Studies of where the law breaks: input gain, noise, sampling, delay, saturation (docs/method.md §4)."""

from mfsmc.studies.studies import STUDIES, StudyResult, run_study, write_study

__all__ = ["STUDIES", "StudyResult", "run_study", "write_study"]
