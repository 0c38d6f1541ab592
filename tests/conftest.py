"""Hypothesis draws the same examples on every run of the suite (a failure is reproducible and CI is
not a lottery); ``MCQUAD_HYPOTHESIS=explore`` draws new ones each run, to search further."""

import os

from hypothesis import settings

settings.register_profile("suite", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False, database=None)
settings.load_profile(os.environ.get("MCQUAD_HYPOTHESIS", "suite"))
