"""The install targets keep torch on the local CPU wheel.

An unconstrained resolve takes PyPI's newest torch, a CUDA build of several GB (the upgrade canary once
pulled torch 2.14.1 and 18 nvidia packages). These checks read the Makefile's recipes with `make -n`, so
they run nothing.
"""
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")


def recipe(target: str) -> list[str]:
    out = subprocess.run(["make", "-n", "-C", str(ROOT), target, "VENV=/nonexistent/venv"], capture_output=True,
                         text=True, check=True).stdout
    return [line for line in out.splitlines() if re.search(r"\bpip install\b", line)]


def torch_pin() -> str:
    pins = [ln.strip() for ln in (ROOT / "requirements" / "torch-cpu.in").read_text().splitlines()
            if ln.strip().startswith("torch==")]
    assert len(pins) == 1, "requirements/torch-cpu.in must pin torch exactly once"
    return pins[0]


def test_the_lock_pins_the_same_cpu_torch_as_torch_cpu_in():
    pin = torch_pin()
    assert pin.endswith("+cpu"), pin
    lock = (ROOT / "requirements" / "lock.txt").read_text()
    assert re.search(rf"^{re.escape(pin)}\b", lock, re.M), f"lock.txt does not pin {pin}"


def test_every_resolving_install_of_the_canary_is_constrained_to_the_cpu_torch():
    lines = recipe("test-latest")
    resolving = [ln for ln in lines if "--no-deps" not in ln]
    assert resolving, lines
    for ln in resolving:
        assert "-c requirements/torch-cpu.in" in ln or "-r requirements/torch-cpu.in" in ln, ln


def test_the_locked_install_takes_hashes_and_no_resolver():
    lines = recipe("all")
    locked = [ln for ln in lines if "requirements/lock.txt" in ln]
    assert locked and all("--require-hashes" in ln and "--no-deps" in ln for ln in locked), lines
