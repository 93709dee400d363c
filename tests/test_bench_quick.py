"""The quick modes of the accuracy and stability benchmarks (issue 8) run in CI: the stability
matrix fails when a case that must stay stable blows up or a case that must stop does not."""

from __future__ import annotations

import subprocess
import sys

from conftest import REPO


def test_stability_matrix_quick(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "bench" / "stability.py"), "--quick",
                           "--workdir", str(tmp_path), "--out", str(tmp_path / "table.md")],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    table = (tmp_path / "table.md").read_text()
    assert table.count("| stable |") >= 8 and table.count("| stop |") >= 5
    assert "(FAIL)" not in table
