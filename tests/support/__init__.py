"""Test-support modules (tests/ is on sys.path through tests/conftest.py): ``from support import captures``."""
