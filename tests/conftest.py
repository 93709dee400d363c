"""Shared helpers for the USER-RUBBLE test suite.

Every test builds a tiny system, runs it with the plugin loaded and compares with an analytic
or independent reference.
"""

from __future__ import annotations

import textwrap
from types import SimpleNamespace
from pathlib import Path

import pytest

from rubble import runtime

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def lmp():
    """A fresh LAMMPS instance (units si) with the plugin loaded; closed after the test."""
    inst = runtime.lammps_instance()
    yield inst
    inst.close()


def run_lammps(script: str, tmp_path: Path, nprocs: int = 1, variables=None, check=True,
               name="in.test", timeout=600):
    """Write ``script`` to ``tmp_path/name`` and run it with the ``lmp`` executable.

    Returns the completed process (``.output`` holds stdout+stderr). With ``check=False`` a
    LAMMPS error does not raise; the caller inspects ``returncode`` and ``output``.
    """
    deck = tmp_path / name
    deck.write_text(textwrap.dedent(script))
    try:
        return runtime.run_deck(deck, variables, nprocs=nprocs, cwd=tmp_path, timeout=timeout)
    except runtime.LammpsError as e:
        if check:
            raise AssertionError(f"LAMMPS failed:\n{e.output[-4000:]}") from None
        return SimpleNamespace(returncode=1, output=e.output)


def lammps_error(proc) -> str:
    """The ERROR line of a failed run (empty if none)."""
    for line in proc.output.splitlines():
        if "ERROR" in line:
            return line
    return ""
