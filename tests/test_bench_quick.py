"""The quick modes of the accuracy and stability benchmarks (issue 8) run in CI: the stability
matrix fails when a case that must stay stable blows up or a case that must stop does not."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import REPO, cohesionless_failure

pytestmark = [pytest.mark.lammps, pytest.mark.slow]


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


def test_calibration_bench_scores_stored_rows_against_table1(tmp_path):
    """bench/triaxial_calibration.py --rows: stored runs on a known Drucker-Prager line are
    fitted and scored against Table 1. Set 6 exactly on its published line, E and nu meets the
    targets; set 1 two degrees above its phi does not; a set Table 1 does not give is left out."""
    import json

    import pytest

    from rubble.analysis.published import TABLE1
    from rubble.theory import dp_slope

    rows = []
    for set_no, phi, mu in ((6, 40.6, 0.5), (1, 32.3, 0.3), (None, 45.0, 0.8)):
        pub = TABLE1[set_no] if set_no else TABLE1[6]
        for s3, e in zip((50e3, 100e3, 200e3), pub.E):
            i1, sj = cohesionless_failure(s3, phi)
            assert sj / i1 == pytest.approx(dp_slope(phi))
            rows.append(dict(mu=mu, beta=mu if set_no else 0.5, c=0.0, sigma3=s3, slip="reset",
                             I1=i1, sqrtJ2=sj, E=e, nu=pub.nu))
    path = tmp_path / "rows.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    proc = subprocess.run([sys.executable, str(REPO / "bench" / "triaxial_calibration.py"),
                           "--rows", str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    table = [ln for ln in proc.stdout.splitlines() if ln.startswith("| ") and not ln.startswith("| set ")]
    by_set = {ln.split("|")[1].strip(): ln for ln in table}
    assert set(by_set) == {"6", "1"}
    assert "| 40.6 [" in by_set["6"] and by_set["6"].rstrip().endswith("| yes |")
    assert "| 32.3 [" in by_set["1"] and by_set["1"].rstrip().endswith("| no |")


def test_spinup_cost_ends_with_one_summary_line_per_rank_count(tmp_path):
    """bench/spinup_cost.py ends with a SUMMARY line per rank count, the same fields each time
    (ms per step, gravity share, evaluations per 1,000 steps, hours per path), for tracking."""
    proc = subprocess.run([sys.executable, str(REPO / "bench" / "spinup_cost.py"), "--quick"],
                          capture_output=True, text=True, timeout=1200, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    lines = [ln.split() for ln in proc.stdout.splitlines() if ln.startswith("SUMMARY ")]
    assert [dict(w.split("=") for w in ln[1:])["ranks"] for ln in lines] == ["1", "2"]
    for ln in lines:
        f = dict(w.split("=") for w in ln[1:])
        assert set(f) == {"preset", "ranks", "ms_per_step", "gravity_share",
                          "evaluations_per_1000_steps", "hours_per_path"}
        assert float(f["ms_per_step"]) > 0 and 0 < float(f["gravity_share"]) < 1

