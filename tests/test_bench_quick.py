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


def test_error_vs_runtime_quick(tmp_path):
    import json

    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(REPO / "bench" / "error_vs_runtime.py"), "--quick",
                           "--knobs", "dt,theta,skin", "--workdir", str(tmp_path),
                           "--out", str(out)], capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    rows = json.loads((out / "error_vs_runtime.json").read_text())
    dt = [r for r in rows if r["knob"] == "dt"]
    # finer steps are more accurate: the energy residual falls by >10x from tau/10 to tau/100
    assert dt[0]["x"] == 10 and dt[-1]["x"] == 100
    assert dt[-1]["energy_residual"] < 0.1 * dt[0]["energy_residual"]
    assert dt[-1]["restitution_err"] < dt[0]["restitution_err"]
    theta = [r for r in rows if r["knob"] == "theta"]
    errs = [r["rms_force_err"] for r in theta]
    assert errs == sorted(errs) and errs[2] < 1e-3  # theta = 0.5 meets the 1e-3 target
    skin = [r for r in rows if r["knob"] == "skin" and r["mode"] == "check"]
    assert all(r["lost_contacts"] == 0 for r in skin)  # the rebuild check never loses one
    assert (out / "dt.png").exists() and (out / "error_vs_runtime.md").exists()
