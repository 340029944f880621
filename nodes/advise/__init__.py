"""Advice: the methods database (methods.yaml), `recommend` and `compare` (`splatbridge recommend`, cli.py)."""

from . import advice, methods  # noqa: F401
from .advice import GOALS, SOURCES, TARGETS, compare, recommend  # noqa: F401
from .methods import check_references, find_method, load_methods  # noqa: F401
