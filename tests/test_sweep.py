"""rubble sweep: grids, resumability, tables and figures, SLURM emission (the paper's grids,
Zhang et al. 2018)."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import cohesionless_failure

from rubble.drivers import sweep

HERE = Path(__file__).resolve().parent


@pytest.mark.unit
def test_spec_grids_have_the_published_shape():
    tri = sweep.spec_cases("triaxial")
    spin = sweep.spec_cases("spinup")
    assert len(sweep.triaxial_parameter_sets()) == 3 * 4 + 5 and len(tri) == 17 * 3
    assert len(sweep.spinup_parameter_sets()) == 2 * 3 + 5 and len(spin) == 11 * 3
    assert {c["sigma3"] for c in tri} == {50e3, 100e3, 200e3}
    assert {c["rho_bulk"] for c in spin} == {1800.0, 2400.0, 3000.0}
    # the study's particle densities: 3.3 g/cc for its 2.4 g/cc bodies, the same ratio else
    assert {(c["rho_bulk"], c["rho_p"]) for c in spin} == {(1800.0, 2475.0), (2400.0, 3300.0),
                                                           (3000.0, 4125.0)}
    assert len({sweep.case_id(c) for c in tri}) == len(tri)
    assert len({sweep.case_id(c) for c in spin}) == len(spin)


@pytest.mark.lammps
def test_grid_files_in_inputs_are_subsets_of_the_paper_grid():
    """The grid files of inputs/sweeps load, and their material cases are cases of the paper's
    grid of their kind (so their results sit in the same tables)."""
    inner = {"spinup": "rho_bulk", "triaxial": "sigma3"}
    paper = {kind: {(c["mu_s"], c["beta"], c["c"], c[key]) for c in sweep.spec_cases(kind)}
             for kind, key in inner.items()}
    files = sorted((HERE.parent / "inputs" / "sweeps").glob("*.json"))
    assert {sweep.load_grid(f)["kind"] for f in files} == {"spinup", "triaxial"}
    for f in files:
        g = sweep.load_grid(f)
        key = inner[g["kind"]]
        for c in g["cases"]:
            assert (c["mu_s"], c["beta"], c["c"], c[key]) in paper[g["kind"]], (f.name, c)


def grid_file(tmp_path):
    g = {"kind": "triaxial", "runner": "sweep_synthetic:case",
         "grid": {"mu_s": [0.5, 1.0], "beta": [0.5], "c": [0.0], "sigma3": [50e3, 100e3, 200e3]}}
    p = tmp_path / "grid.json"
    p.write_text(json.dumps(g))
    return p


def rubble_cli(args, tmp_path, extra_env=None):
    # the tests' directory (for the synthetic runner) in front of the caller's PYTHONPATH
    path = [str(HERE)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(path), **(extra_env or {}))
    return subprocess.run([str(Path(sys.executable).parent / "rubble")] + args, cwd=tmp_path,
                          env=env, capture_output=True, text=True)


@pytest.mark.unit
def test_sweep_end_to_end_resumes_after_interruption(tmp_path):
    out = tmp_path / "sw"
    args = ["sweep", "run", "--grid", str(grid_file(tmp_path)), "--outdir", str(out), "-j", "2"]
    # first attempt: the 200 kPa cases crash, the others finish and are kept
    first = rubble_cli(args, tmp_path, {"RUBBLE_TEST_CRASH_ON": "200000.0"})
    assert first.returncode == 1 and "2 case(s) failed" in first.stderr
    done = sorted(p.parent.name for p in out.glob("cases/*/result.json"))
    assert len(done) == 4
    calls_before = (out / "calls.log").read_text().count("\n")
    assert calls_before == 6
    # restart: only the two failed cases run again
    second = rubble_cli(args, tmp_path)
    assert second.returncode == 0, second.stderr
    calls = (out / "calls.log").read_text().splitlines()
    assert len(calls) == 8 and all("200000.0" in c for c in calls[6:])
    # a third run has nothing to do
    third = rubble_cli(args, tmp_path)
    assert third.returncode == 0
    assert len((out / "calls.log").read_text().splitlines()) == 8
    # tables shaped like the grid, with the known friction angle recovered
    rows = list(csv.DictReader(open(out / "triaxial_table.csv")))
    assert len(rows) == 2
    for r in rows:
        expect = 32.0 + 10 * (float(r["mu_s"]) - 0.5)
        assert float(r["phi"]) == pytest.approx(expect, abs=1e-6)
        assert float(r["phi_lo"]) <= expect <= float(r["phi_hi"])
        # both intervals, the normal-quantile one inside the Student-t one
        assert (float(r["phi_lo"]) <= float(r["phi_lo_normal"]) <= expect
                <= float(r["phi_hi_normal"]) <= float(r["phi_hi"]))
        assert float(r["C_lo"]) <= float(r["C_lo_normal"]) <= float(r["C_hi_normal"]) <= float(r["C_hi"])
        assert abs(float(r["C"])) < 1e-6 * 1e5
        assert float(r["E@50kPa"]) == pytest.approx(1.5e7)
    md = (out / "triaxial_table.md").read_text()
    assert md.startswith("| mu_s | beta | c | E@50kPa | nu@50kPa")
    assert "6 of 6 cases finished" in md
    assert "| phi (deg) | phi t90 | phi z90 | C (Pa) | C t90 | C z90 |" in md
    assert (out / "triaxial_phi.png").stat().st_size > 1000


@pytest.mark.unit
def test_slurm_array_matches_cases(tmp_path):
    out = tmp_path / "sl"
    r = rubble_cli(["sweep", "slurm", "--grid", "spinup", "--preset", "paper", "-np", "64",
                    "--outdir", str(out)], tmp_path)
    assert r.returncode == 0, r.stderr
    text = (out / "sweep.sbatch").read_text()
    assert "#SBATCH --array=0-32" in text and "#SBATCH --ntasks=64" in text
    assert "rubble sweep case" in text and "--index $SLURM_ARRAY_TASK_ID" in text
    meta = json.loads((out / "sweep.json").read_text())
    assert len(meta["cases"]) == 33 and meta["preset"] == "paper"


@pytest.mark.unit
def test_one_slurm_task_runs_one_case(tmp_path):
    out = tmp_path / "one"
    g = grid_file(tmp_path)
    meta = sweep.load_grid(g)
    sweep.write_slurm(meta["kind"], meta["cases"], out, "test", 1, runner=meta["runner"])
    r = rubble_cli(["sweep", "case", "--sweep", str(out / "sweep.json"), "--index", "4"], tmp_path)
    assert r.returncode == 0, r.stderr
    done = list(out.glob("cases/*/result.json"))
    assert len(done) == 1 and sweep.case_id(meta["cases"][4]) == done[0].parent.name


@pytest.mark.unit
def test_bad_grid_is_a_user_error(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"cases": []}))
    r = rubble_cli(["sweep", "run", "--grid", str(bad), "--outdir", str(tmp_path / "x")], tmp_path)
    assert r.returncode == 1 and r.stderr.startswith("Error: ") and "kind" in r.stderr


@pytest.mark.lammps
@pytest.mark.slow
def test_real_triaxial_sweep_of_tiny_cases(tmp_path):
    """Three tiny triaxial cases (one parameter set, three pressures) through the real deck:
    tables with E and nu per pressure, the Drucker-Prager row and the figure."""
    g = {"kind": "triaxial",
         "grid": {"mu_s": [0.5], "beta": [0.5], "c": [0.0], "sigma3": [50e3, 100e3, 200e3]}}
    (tmp_path / "g.json").write_text(json.dumps(g))
    out = tmp_path / "tri"
    r = rubble_cli(["sweep", "run", "--grid", str(tmp_path / "g.json"), "--preset", "test",
                    "--outdir", str(out), "-np", "2", "--quiet"], tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    rows = list(csv.DictReader(open(out / "triaxial_table.csv")))
    assert len(rows) == 1
    row = rows[0]
    for p in ("50", "100", "200"):
        assert 1e6 < float(row[f"E@{p}kPa"]) < 1e9
    # the range of tests/test_triaxial.py for this dense specimen and mu_S = beta = 0.5
    assert 25 < float(row["phi"]) < 55
    assert float(row["phi_lo"]) < float(row["phi"]) < float(row["phi_hi"])
    assert (out / "triaxial_phi.png").exists() and (out / "triaxial_table.md").exists()
    # the specimen was prepared once and shared by the three cases
    assert len(list((out / "specimens").glob("specimen_*.in"))) == 1


@pytest.mark.lammps
@pytest.mark.slow
def test_real_spinup_sweep_case_finds_critical_period(tmp_path):
    """One tiny spin-up case through the real decks: the path disrupts, the holds restarted from
    it bracket T_c (creeping below, stable above) to the preset's tolerance, and the failure
    point of the last stable hold comes from the RVE stresses."""
    g = {"kind": "spinup",
         "grid": {"mu_s": [0.5], "beta": [0.5], "c": [0.0], "rho_bulk": [2400.0]}}
    (tmp_path / "g.json").write_text(json.dumps(g))
    out = tmp_path / "spin"
    r = rubble_cli(["sweep", "run", "--grid", str(tmp_path / "g.json"), "--preset", "test",
                    "--outdir", str(out), "-np", "2", "--quiet"], tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    res = json.loads(next(out.glob("cases/*/result.json")).read_text())["result"]
    ladder = res["ladder"]
    creep = [T for T, c in ladder if c]
    stable = [T for T, c in ladder if not c]
    assert creep and stable
    # the accelerated path disrupts below T_c; T_c is the shortest stable period tried and lies
    # above every creeping one, within the bisection tolerance (300 s for the test preset)
    assert res["T_disruption_h"] * 3600 <= max(creep) < res["T_c_s"] == min(stable)
    assert res["T_c_s"] - max(creep) <= 300.0
    assert res["T_c_s"] < 4 * 3600
    assert res["I1"] > 0 and res["sqrtJ2"] > 0
    assert "T_c@2.4" in (out / "spinup_table.md").read_text()
    # the per-case table: T_c in seconds and the failure point's angle, from the same result
    from rubble.theory import friction_angle

    lines = (out / "spinup_cases.md").read_text().splitlines()
    head = [h.strip() for h in lines[0].split("|")[1:-1]]
    row = dict(zip(head, (c.strip() for c in next(ln for ln in lines if ln.startswith("| 0.5 "))
                          .split("|")[1:-1])))
    assert float(row["T_c (s)"]) == round(res["T_c_s"])
    # the bisection's final bracket, stored: the longest creeping hold below T_c, then T_c
    assert res["bracket"] == [max(creep), res["T_c_s"]]
    assert row["bracket (s)"] == f"({max(creep):.0f}, {res['T_c_s']:.0f}]"
    assert abs(float(row["phi of the point (deg)"])
               - friction_angle(res["sqrtJ2"] / res["I1"])) < 0.06
    # the densities and the failure mode of the case, from its result
    assert float(row["true rho_B (g/cc)"]) == pytest.approx(res["rho_bulk_hull"] / 1e3, abs=6e-4)
    assert row["largest fragment"] == f"{res['largest_fragment_fraction']:.3f}"


def _run_until(args, cwd, ready, timeout=900, stdout=None):
    """Start ``rubble args`` in its own process group and SIGKILL the whole group (LAMMPS
    included) as soon as ``ready()`` is true; returns whether it was killed before finishing.
    ``stdout``: a file for its output (default: discarded)."""
    import signal
    import time

    path = [str(HERE)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(path))
    proc = subprocess.Popen([str(Path(sys.executable).parent / "rubble")] + args, cwd=cwd,
                            env=env, stdout=stdout or subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.time()
    while proc.poll() is None and time.time() - t0 < timeout:
        if ready():
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            return True
        time.sleep(0.02)
    return False


def _pieces_running(rundir: Path, done: int) -> bool:
    """At least ``done`` pieces of a segmented run are recorded and the next one has written
    thermo output (it is in the middle of its steps)."""
    man, piece = rundir / "segments.json", rundir / "log.piece.lammps"
    try:
        n = len(json.loads(man.read_text())["pieces"]) if man.is_file() else 0
        return n >= done and piece.is_file() and "spinup: step" in piece.read_text()
    except (ValueError, OSError):      # a file being replaced this very moment
        return False


@pytest.mark.lammps
@pytest.mark.slow
def test_a_killed_body_preparation_resumes_to_the_same_body(tmp_path):
    """A body preparation in pieces (the tiny body in pieces of 3,000 steps), killed in the
    middle of its collapse, parked (`rubble spinup park`) and run on from a copy elsewhere,
    killed there in the middle of its settling hold, then finished both in place and from a
    second parked copy, gives the same body and report, to the last digit, as the same
    preparation run without interruption; the packed logs name no path of the machine."""
    def args(bodies):
        return ["spinup", "prepare", "--preset", "tiny", "--bodies", str(bodies),
                "--prep-segment", "3000", "-np", "1"]

    r = rubble_cli(args(tmp_path / "ref"), tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    want = json.loads((tmp_path / "ref/tiny/report.json").read_text())
    want_body = (tmp_path / "ref/tiny/body.data").read_bytes()
    assert want["prep_segment"] == 3000 and want["kn_factor"] > 0

    def running(d, done, marker):
        man, piece = d / "segments.json", d / "log.piece.lammps"
        try:
            n = len(json.loads(man.read_text())["pieces"]) if man.is_file() else 0
            return n >= done and piece.is_file() and marker in piece.read_text()
        except (ValueError, OSError):
            return False

    def park(bodies, to):
        r = rubble_cli(["spinup", "park", "--preset", "tiny", "--bodies", str(bodies), "--to",
                        str(to)], tmp_path)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
        tar_path = to / "tiny" / "prep.tar.gz"
        with tarfile.open(tar_path) as tar:
            for m in tar.getmembers():
                assert str(tmp_path) not in tar.extractfile(m).read().decode("latin-1"), m.name
        return tar_path

    # A: killed in its collapse's third piece (the collapse is 12,202 steps: five pieces)
    a = tmp_path / "A" / "tiny"
    assert _run_until(args(tmp_path / "A"), tmp_path,
                      lambda: running(a / "collapse", 2, "Step"))
    assert not (a / "report.json").exists()
    done = len(json.loads((a / "collapse" / "segments.json").read_text())["pieces"])
    tar = park(tmp_path / "A", tmp_path / "P1")
    # B: a copy elsewhere goes on from the collapse's last piece, and is killed in the settling
    # hold (6,242 steps: three pieces) after its first piece
    b = tmp_path / "B" / "tiny"
    b.mkdir(parents=True)
    shutil.copy(tar, b / "prep.tar.gz")
    with open(tmp_path / "b.log", "w") as fh:
        assert _run_until(args(tmp_path / "B"), tmp_path,
                          lambda: running(b / "settle", 1, "spinup: step"), stdout=fh)
    log = (tmp_path / "b.log").read_text()
    assert "unpacked the parked preparation" in log
    assert f"piece {done + 1} from step {3000 * done}" in log
    assert "kn_factor" not in json.loads((b / "report.json").read_text())
    tar2 = park(tmp_path / "B", tmp_path / "P2")
    # finished in place, and from the second parked copy
    r = rubble_cli(args(tmp_path / "B"), tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert "resuming its settling hold" in r.stdout and "settle: piece 2 from step" in r.stdout
    c = tmp_path / "C" / "tiny"
    c.mkdir(parents=True)
    shutil.copy(tar2, c / "prep.tar.gz")
    r = rubble_cli(args(tmp_path / "C"), tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert "settle: piece 2 from step" in r.stdout
    for body in (b, c):
        assert json.loads((body / "report.json").read_text()) == want
        assert (body / "body.data").read_bytes() == want_body
        assert not (body / "collapse").exists() and not (body / "settle").exists()
    # a finished body has nothing to park
    r = rubble_cli(["spinup", "park", "--preset", "tiny", "--bodies", str(tmp_path / "C"),
                    "--to", str(tmp_path / "P3")], tmp_path)
    assert r.returncode != 0 and "no unfinished preparation" in r.stderr


@pytest.fixture(scope="module")
def tiny_case_reference(tmp_path_factory):
    """The grid of one tiny spin-up case and that case run without interruption: the reference
    of the resume and park tests (one run for both)."""
    base = tmp_path_factory.mktemp("tiny_case")
    g = {"kind": "spinup",
         "grid": {"mu_s": [0.5], "beta": [0.5], "c": [0.0], "rho_bulk": [2400.0],
                  "rho_p": [3300.0]}}
    (base / "g.json").write_text(json.dumps(g))
    ref = base / "ref"
    r = rubble_cli(["sweep", "run", "--grid", str(base / "g.json"), "--preset", "test",
                    "--outdir", str(ref), "-np", "1", "--quiet"], base)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    return base / "g.json", ref


@pytest.mark.lammps
@pytest.mark.slow
def test_a_killed_spinup_case_resumes_to_the_same_critical_period(tmp_path, tiny_case_reference):
    """A spin-up case killed (SIGKILL of the sweep and its LAMMPS) in the middle of its path, and
    again in the middle of a hold, then run again with the same command, continues from its
    last restart files and reaches the same T_c, bracket, ladder and disruption period, to the
    last digit, as the same case run without interruption."""
    grid, ref = tiny_case_reference

    def args(out):
        return ["sweep", "run", "--grid", str(grid), "--preset", "test",
                "--outdir", str(out), "-np", "1", "--quiet"]

    want = json.loads(next(ref.glob("cases/*/result.json")).read_text())["result"]
    # the same prepared body, so that only the interruptions differ
    out = tmp_path / "killed"
    shutil.copytree(ref / "bodies", out / "bodies")
    path = out / "cases" / sweep.case_id(sweep.load_grid(grid)["cases"][0]) / "path"
    assert _run_until(args(out), tmp_path, lambda: _pieces_running(path, 2))
    assert not (path / "summary.json").exists()
    pieces = len(json.loads((path / "segments.json").read_text())["pieces"])

    def hold_running():
        return any(_pieces_running(h, 1) for h in path.glob("hold_*"))

    assert _run_until(args(out), tmp_path, hold_running)
    # the second attempt went on from the path's last piece, not from its start
    log = (path / "log.lammps").read_text()
    assert log.count("Reading data file") == 1
    assert log.count("Reading restart file") == len(json.loads(
        (path / "segments.json").read_text())["pieces"]) >= pieces
    r = rubble_cli(args(out), tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    got = json.loads(next(out.glob("cases/*/result.json")).read_text())["result"]
    for k in ("T_c_s", "bracket", "ladder", "T_disruption_h", "I1", "sqrtJ2"):
        assert got[k] == want[k], k
    # the case's wall time counts every attempt's pieces: the path's (each piece's, recorded in
    # segments.json) and every hold's, not only what the last call ran
    man = json.loads((path / "segments.json").read_text())
    walls = [p["wall_s"] for p in man["pieces"]] + [man["final_wall_s"]]
    assert all(w > 0 for w in walls)
    assert got["path_wall_s"] == pytest.approx(sum(walls), rel=1e-12)
    holds = [json.loads(h.read_text())["wall_s"] for h in path.glob("hold_*/hold.json")]
    assert got["holds_wall_s"] == pytest.approx(sum(holds), rel=1e-12) and min(holds) > 0
    rec = json.loads(next(out.glob("cases/*/result.json")).read_text())
    assert rec["wall_seconds"] == pytest.approx(got["path_wall_s"] + got["holds_wall_s"])


@pytest.mark.unit
def test_spinup_case_passes_the_gravity_solver_keys_to_the_deck(tmp_path, monkeypatch):
    """Grid keys grav_mode, theta and grav_every reach the spin-up deck's variables; the other
    contact parameters keep their deck names; a grid without them leaves the deck defaults."""
    from rubble.drivers import spinup

    seen = []

    class Stop(Exception):
        pass

    def fake_run(outdir, preset, bodies_dir, v, nprocs=1, segment=None):
        seen.append(dict(v))
        raise Stop

    from rubble.drivers.sweep import cases

    monkeypatch.setattr(spinup, "ensure_body", lambda *a, **k: None)
    monkeypatch.setattr(cases, "density_report", lambda *a, **k: {})
    monkeypatch.setattr(spinup, "run_spinup", fake_run)
    work = tmp_path / "sw" / "cases" / "one"
    work.mkdir(parents=True)
    base = dict(mu_s=0.5, beta=0.3, c=0.0, rho_bulk=2400.0)
    for extra in ({"grav_mode": "fmm", "theta": 0.55, "grav_every": 2}, {}, {"rho_p": 3300.0}):
        with pytest.raises(Stop):
            sweep.spinup_case(dict(base, **extra), "test", work, 1)
    assert seen[0]["grav_mode"] == "fmm" and seen[0]["theta"] == 0.55
    assert seen[0]["grav_every"] == 2 and seen[0]["mu_S"] == 0.5 and seen[0]["beta"] == 0.3
    assert not {"grav_mode", "theta", "grav_every", "rho_p"} & set(seen[1])
    # the particle density, when the case gives it (the study's convention), reaches the deck
    assert seen[2]["rho_p"] == 3300.0 and seen[2]["rho_B"] == 2400.0
    # the case directory name keeps the solver apart from the tree-mode case of the same set
    assert sweep.case_id(dict(base, grav_mode="fmm")) != sweep.case_id(base)


@pytest.mark.lammps
def test_triaxial_case_passes_the_deck_keys_and_checks_them(tmp_path, monkeypatch):
    """Grid keys slip and overlap_stop reach in.triaxial's variables (and only when given);
    a slip rule the pair style does not know, or a non-positive overlap_stop, is a grid error
    before anything runs."""
    from rubble.drivers import triaxial

    seen = []

    class Stop(Exception):
        pass

    def fake_run(spec, **kw):
        seen.append(kw.get("extra"))
        raise Stop

    monkeypatch.setattr(triaxial, "run_test", fake_run)
    work = tmp_path / "sw" / "cases" / "one"
    (tmp_path / "sw" / "specimens").mkdir(parents=True)
    (tmp_path / "sw" / "specimens" / "specimen_tiny.in").write_text("# prepared\n")
    (tmp_path / "sw" / "specimens" / "specimen_tiny.json").write_text(
        json.dumps(dict(mu_prep=triaxial.MU_PREP, packing=0.6, cn=5.0)))
    base = dict(mu_s=1.0, beta=1.0, c=0.0, sigma3=2e5)
    for extra in ({"slip": "reset", "overlap_stop": 0.3}, {}, {"kn": 4 * 5.1e6}):
        with pytest.raises(Stop):
            sweep.triaxial_case(dict(base, **extra), "test", work, 1)
    # a case's k_N comes with the time step that keeps the paper's steps per collision
    assert seen == [{"slip": "reset", "overlap_stop": 0.3}, {},
                    {"kn": 4 * 5.1e6, "dt": pytest.approx(3.6e-6 / 2, rel=1e-12)}]
    sweep.validate_cases("triaxial", [dict(base, slip="truncate")])
    with pytest.raises(ValueError, match="slip must be one of truncate, reset"):
        sweep.validate_cases("triaxial", [dict(base, slip="drag")])
    with pytest.raises(ValueError, match="overlap_stop must be > 0"):
        sweep.validate_cases("triaxial", [dict(base, overlap_stop=0)])
    assert sweep.case_id(dict(base, slip="reset")) != sweep.case_id(base)
    # a shared specimen of another preparation (the dense one, or one from before the record)
    # is refused, naming the fix, instead of mixing two specimens in one grid
    for rec in (dict(mu_prep=0.0, packing=0.64, cn=5.3), None):
        spec_json = tmp_path / "sw" / "specimens" / "specimen_tiny.json"
        if rec is None:
            spec_json.unlink()
        else:
            spec_json.write_text(json.dumps(rec))
        with pytest.raises(RuntimeError, match="not by the production preparation"):
            sweep.triaxial_case(base, "test", work, 1)


def _fake_sweep(outdir, cases, values):
    sweep.write_json_atomic(outdir / "sweep.json", dict(kind="spinup", runner=None,
                                                        preset="test", cases=cases))
    for c, v in zip(cases, values):
        sweep.write_json_atomic(sweep.result_path(outdir, c), dict(params=c, result=dict(T_c=v)))


@pytest.mark.unit
def test_compare_pairs_cases_across_solver_settings(tmp_path):
    """sweep compare matches the cases of two sweeps on their parameters without the solver
    keys and reports the differences (known here), the count within a tolerance and a plot."""
    base = [dict(mu_s=m, beta=0.5, c=0.0, rho_bulk=r) for m in (0.5, 1.0) for r in (1800.0, 2400.0)]
    tree = [3.0, 2.6, 3.2, 2.8]
    shift = [0.01, -0.02, 0.5, 0.0]
    _fake_sweep(tmp_path / "tree", base, tree)
    # the other sweep has one case fewer and the solver key on every case
    other = [dict(c, grav_mode="fmm") for c in base[:3]]
    _fake_sweep(tmp_path / "fmm", other, [t + d for t, d in zip(tree, shift)])
    c = sweep.compare(tmp_path / "tree", tmp_path / "fmm", tol=0.05, plot=tmp_path / "c.png")
    assert c["quantity"] == "T_c" and c["n"] == 3 and c["within"] == 2
    assert c["mean"] == pytest.approx((0.01 - 0.02 + 0.5) / 3)
    assert c["max_abs"] == pytest.approx(0.5)
    assert (tmp_path / "c.png").stat().st_size > 1000
    r = rubble_cli(["sweep", "compare", "--outdir", str(tmp_path / "tree"), "--other",
                    str(tmp_path / "fmm"), "--tol", "0.05"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "3 matched cases" in r.stdout and "2 of 3 within +-0.05" in r.stdout
    # nothing in common is a clear user error
    _fake_sweep(tmp_path / "none", [dict(mu_s=0.3, beta=0.5, c=0.0, rho_bulk=1800.0)], [3.0])
    bad = rubble_cli(["sweep", "compare", "--outdir", str(tmp_path / "tree"), "--other",
                      str(tmp_path / "none")], tmp_path)
    assert bad.returncode != 0 and "no case of" in bad.stderr


@pytest.mark.lammps
def test_theory_figure_draws_the_limit_for_the_body_the_sweep_ran_on(tmp_path):
    """sweep theory takes the body's semi-axes from the sweep's prepared body (half its
    principal extensions), not from a fixed size, and says so when the body is missing."""
    from rubble import theory
    from rubble.drivers.sweep import SPINUP_PRESETS

    spin = tmp_path / "spin"
    case = dict(mu_s=0.5, beta=0.5, c=0.0, rho_bulk=2400.0)
    sweep.write_json_atomic(spin / "sweep.json", dict(kind="spinup", runner=None, preset="low",
                                                      cases=[case]))
    sweep.write_json_atomic(sweep.result_path(spin, case),
                            dict(params=case, result=dict(T_c=2.3, T_c_s=8280.0)))
    tri = tmp_path / "tri"
    cases = [dict(mu_s=0.5, beta=0.5, c=0.0, sigma3=s) for s in (5e4, 1e5, 2e5)]
    sweep.write_json_atomic(tri / "sweep.json", dict(kind="triaxial", runner=None, preset="test",
                                                     cases=cases))
    for c in cases:
        # failure points on the cohesionless line of phi = 40 deg (q from Mohr-Coulomb)
        i1, sj = cohesionless_failure(c["sigma3"], 40.0)
        assert sj / i1 == pytest.approx(theory.dp_slope(40.0))
        sweep.write_json_atomic(sweep.result_path(tri, c),
                                dict(params=c, result=dict(I1=i1, sqrtJ2=sj, E=1e8, nu=0.25)))
    with pytest.raises(ValueError, match="no prepared body"):
        sweep.theory_figure(spin, tri, tmp_path / "t.png")
    body = spin / "bodies" / SPINUP_PRESETS["low"].body
    body.mkdir(parents=True)
    (body / "report.json").write_text(json.dumps(dict(a1=1060.0, a2=1040.0, a3=950.0)))
    assert sweep.body_semi_axes(spin) == (530.0, 520.0, 475.0)
    p = sweep.theory_figure(spin, tri, tmp_path / "t.png")
    assert p.stat().st_size > 1000


@pytest.mark.lammps
def test_collect_keeps_the_rows_of_an_optional_key_apart(tmp_path):
    """A triaxial sweep over both slip rules gives one Drucker-Prager row per rule, named in
    the table, each fitted through its own three points (known lines of 30 and 40 degrees)."""
    cases, results = [], []
    for slip, phi in (("truncate", 40.0), ("reset", 30.0)):
        for s3 in (5e4, 1e5, 2e5):
            cases.append(dict(mu_s=0.5, beta=0.5, c=0.0, sigma3=s3, slip=slip))
            i1, sj = cohesionless_failure(s3, phi)
            results.append(dict(I1=i1, sqrtJ2=sj, E=1e8, nu=0.25))
    sweep.write_json_atomic(tmp_path / "sweep.json", dict(kind="triaxial", runner=None,
                                                          preset="test", cases=cases))
    for c, r in zip(cases, results):
        sweep.write_json_atomic(sweep.result_path(tmp_path, c), dict(params=c, result=r))
    rows = {r["slip"]: r for r in sweep.collect(tmp_path)["rows"]}
    assert rows["truncate"]["phi"] == pytest.approx(40.0)
    assert rows["reset"]["phi"] == pytest.approx(30.0)
    table = (tmp_path / "triaxial_table.md").read_text().splitlines()
    assert "| slip |" in table[0]
    assert any("| reset |" in ln and "| 30.0 |" in ln for ln in table)


@pytest.mark.lammps
def test_collect_shows_table1_only_for_the_sets_it_publishes(tmp_path):
    """The published calibration (Zhang et al. 2018, Table 1) appears next to the rows of the
    sets it gives (set 6: mu_S = beta = 0.5; set 17: the same with c = 313.8 kPa), with its
    values as published, and is blank for a set it does not give (mu_S = 0.8, beta = 0.5)."""
    from rubble.analysis.published import TABLE1, lookup

    assert lookup(0.5, 0.5, 0.0)[0] == 6 and lookup(0.5, 0.5, 3.138e5)[0] == 17
    assert lookup(0.8, 0.5, 0.0) is None and lookup(0.5, 0.5, 1e5) is None
    cases, results = [], []
    for mu, c in ((0.5, 0.0), (0.8, 0.0), (0.5, 313.8e3)):
        for s3 in (5e4, 1e5, 2e5):
            cases.append(dict(mu_s=mu, beta=0.5, c=c, sigma3=s3))
            i1, sj = cohesionless_failure(s3, 40.0)
            results.append(dict(I1=i1 + c, sqrtJ2=sj, E=1e8, nu=0.25))
    sweep.write_json_atomic(tmp_path / "sweep.json", dict(kind="triaxial", runner=None,
                                                          preset="test", cases=cases))
    for case, r in zip(cases, results):
        sweep.write_json_atomic(sweep.result_path(tmp_path, case), dict(params=case, result=r))
    rows = {(r["mu_s"], r["c"]): r for r in sweep.collect(tmp_path)["rows"]}
    assert rows[(0.5, 0.0)]["table1_phi"] == 40.6 and rows[(0.5, 0.0)]["table1_set"] == 6
    assert rows[(0.5, 0.0)]["table1_E_100kPa"] == TABLE1[6].E[1]
    assert rows[(0.5, 313.8e3)]["table1_C"] == 12.2e3
    assert "table1_phi" not in rows[(0.8, 0.0)]
    table = (tmp_path / "triaxial_table.md").read_text().splitlines()
    assert "| Table 1 phi (deg) |" in table[0]
    by_mu = {ln.split("|")[1].strip() + "/" + ln.split("|")[3].strip(): ln for ln in table[2:5]}
    assert "| 40.6 +- 0.5 |" in by_mu["0.5/0"] and "| 0.237 |" in by_mu["0.5/0"]
    assert "| 105.2 / 121.9 / 137.1 |" in by_mu["0.5/0"]
    assert "| 41.8 +- 1.3 | 12.2 +- 8.6 |" in by_mu["0.5/3.14e+05"]
    assert by_mu["0.8/0"].rstrip().endswith("| - | - | - | - | - |")
    # every row has the header's columns
    assert all(ln.count("|") == table[0].count("|") for ln in table[1:5])
    # the published values are not taken for measured ones by a reader of the CSV's E@ columns
    head = (tmp_path / "triaxial_table.csv").read_text().splitlines()[0].split(",")
    assert [h for h in head if "E@" in h] == ["E@50kPa", "E@100kPa", "E@200kPa"]
    assert (tmp_path / "triaxial_phi.png").stat().st_size > 1000
    assert (tmp_path / "triaxial_cohesion.png").stat().st_size > 1000


@pytest.mark.unit
def test_spinup_cases_give_the_scatter_between_body_seeds(tmp_path):
    """spinup_cases.md: cases that differ only in body_seed (the study's case on bodies of
    seeds 1-3) get a section with each body's statistics and the mean, sample standard
    deviation and range of T_c and of the disruption period; a case without a second seed
    gets none."""
    base = dict(mu_s=0.5, beta=0.5, c=0.0, rho_bulk=2400.0, rho_p=3300.0)
    cases = [dict(base, body_seed=k) for k in (3, 1, 2)] + [dict(base, c=100.0)]
    tc, td = {1: 2.5, 2: 2.6, 3: 2.7}, {1: 2.0, 2: 2.2, 3: 2.1}
    res = [dict(T_c=tc[k], T_c_s=tc[k] * 3600, T_disruption_h=td[k], body_n=4900 + k,
                eta_B_radical=0.59, body_cn=5.9, body_alpha1=0.89,
                body_fabric_anisotropy=0.05) for k in (3, 1, 2)] + [dict(T_c=2.4, T_c_s=8640.0)]
    sweep.write_json_atomic(tmp_path / "sweep.json", dict(kind="spinup", runner=None,
                                                          preset="low", cases=cases))
    for c, r in zip(cases, res):
        sweep.write_json_atomic(sweep.result_path(tmp_path, c), dict(params=c, result=r))
    sweep.collect(tmp_path)
    text = (tmp_path / "spinup_cases.md").read_text()
    assert text.count("## Scatter between bodies") == 1
    sec = text[text.index("## Scatter between bodies"):]
    assert "c 0 Pa, rho_B 2.4 g/cc" in sec.splitlines()[0]
    rows = [ln for ln in sec.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    # one row per seed, in seed order, with the body's particle count
    assert [r.split("|")[1].strip() for r in rows] == ["1", "2", "3"]
    assert [r.split("|")[2].strip() for r in rows] == ["4901", "4902", "4903"]
    # 2.5, 2.6, 2.7 h: mean 2.6, sample standard deviation 0.1 (3.8%); 2.0, 2.2, 2.1: 0.1
    assert "T_c over 3 bodies: mean 2.600 h, sample standard deviation 0.100 h (3.8%), " \
           "range 2.500-2.700 h." in sec
    assert "disruption period over 3 bodies: mean 2.100 h, sample standard deviation " \
           "0.100 h (4.8%)" in sec


@pytest.mark.lammps
def test_spinup_cases_table_names_optional_keys_and_the_bracket(tmp_path):
    """spinup_cases.md: a column per optional grid key the sweep sets (here the path's rate,
    ordered as numbers: 0.03 < 0.1 < 0.3 < 3), '-' where a case left it to the preset, and the
    bisection's final bracket (stored, or for an older result rebuilt from its ladder, or with
    the path's disruption period as the lower end when no hold crept)."""
    base = dict(mu_s=0.5, beta=0.5, c=0.0, rho_bulk=2400.0)
    cases = [dict(base, rate=r) for r in (3, 0.3, 0.03, 0.1)] + [base]
    res = [dict(T_c=2.3, T_c_s=8200.0, bracket=[8100.0, 8200.0], T_disruption_h=1.8),
           dict(T_c=2.3, T_c_s=8210.0, ladder=[[9000.0, False], [8150.0, True], [8210.0, False]],
                T_disruption_h=1.8),
           dict(T_c=2.3, T_c_s=8220.0, ladder=[[9000.0, False], [8220.0, False]],
                T_disruption_h=2.0),
           dict(T_c=2.3, T_c_s=8230.0), dict(T_c=2.3, T_c_s=None)]
    sweep.write_json_atomic(tmp_path / "sweep.json", dict(kind="spinup", runner=None,
                                                          preset="low", cases=cases))
    for c, r in zip(cases, res):
        sweep.write_json_atomic(sweep.result_path(tmp_path, c), dict(params=c, result=r))
    sweep.collect(tmp_path)
    table = (tmp_path / "spinup_cases.md").read_text().splitlines()
    head = [h.strip() for h in table[0].split("|")[1:-1]]
    assert head[4] == "rate" and head[7] == "bracket (s)"
    assert all(ln.count("|") == table[0].count("|") for ln in table[1:7])
    rows = [[c.strip() for c in ln.split("|")[1:-1]] for ln in table[2:7]]
    assert [r[4] for r in rows] == ["0.03", "0.1", "0.3", "3", "-"]
    by_rate = {r[4]: r[7] for r in rows}
    assert by_rate["3"] == "(8100, 8200]"          # stored by spinup_case
    assert by_rate["0.3"] == "(8150, 8210]"        # from the ladder: the creeping hold below
    assert by_rate["0.03"] == "(7200, 8220]"       # no hold crept: the disruption period
    assert by_rate["0.1"] == "-" and by_rate["-"] == "-"


@pytest.mark.unit
def test_collect_draws_the_study_figures_of_a_triaxial_sweep(tmp_path):
    """Cases that kept their shear curves (curve.csv.gz) give the study's Fig. 5 (deviator and
    volumetric strain against axial strain, one figure per mu_S and one for the cohesion
    series) and Fig. 6 (failure points and Drucker-Prager lines in the I_1 - sqrt(J_2) plane);
    the curves read back are the ones written."""
    from rubble.drivers import triaxial

    cases = []
    for mu, c in ((0.5, 0.0), (1.0, 0.0), (0.5, 313.8e3)):
        for s3 in (5e4, 1e5, 2e5):
            cases.append(dict(mu_s=mu, beta=0.5, c=c, sigma3=s3))
    sweep.write_json_atomic(tmp_path / "sweep.json", dict(kind="triaxial", runner=None,
                                                          preset="test", cases=cases))
    e1 = np.linspace(0, 0.05, 200)
    for case in cases:
        i1, sj = cohesionless_failure(case["sigma3"], 35.0 + 10 * (case["mu_s"] - 0.5))
        d = sweep.result_path(tmp_path, case).parent
        d.mkdir(parents=True)
        q = np.sqrt(3) * sj * (1 - np.exp(-e1 / 0.005))
        shear = dict(step=np.arange(200.0), eps1=e1, eps_v=-0.3 * e1,
                     sigma1=case["sigma3"] + q, sigma3=np.full(200, case["sigma3"]))
        triaxial.write_curve(d / "curve.csv.gz", shear)
        sweep.write_json_atomic(d / "result.json", dict(params=case, result=dict(
            I1=i1 + case["c"], sqrtJ2=sj, E=1e8, nu=0.25, curve="curve.csv.gz")))
    back = triaxial.read_curve(sweep.result_path(tmp_path, cases[0]).parent / "curve.csv.gz")
    np.testing.assert_allclose(back["eps1"], e1, rtol=1e-9)
    sweep.collect(tmp_path)
    for name in ("triaxial_curves_mu0.5.png", "triaxial_curves_mu1.png",
                 "triaxial_curves_cohesion.png", "triaxial_envelopes.png"):
        assert (tmp_path / name).stat().st_size > 5000, name


@pytest.mark.unit
def test_collect_spinup_study_columns_figures_and_holsapple_periods(tmp_path):
    """A spin-up sweep's grouped table carries the disruption period per density and, for each
    parameter set with a Drucker-Prager fit, the period of Holsapple's upper spin limit for that
    phi and C at the body's true bulk density (not the grid's label) and for the ellipsoid of
    the prepared body's extensions; the cases table has the true bulk density, both eta_B and
    the failure mode; the figures are written."""
    from rubble import theory

    cases, results = [], []
    for c in (0.0, 400.0):
        for rho in (1800.0, 2400.0, 3000.0):
            case = dict(mu_s=0.5, beta=0.5, c=c, rho_bulk=rho, rho_p=rho * 1.375)
            cases.append(case)
            # failure points on a line of 35 degrees through the origin, T_c ~ 1/sqrt(rho)
            i1 = rho * 10.0
            results.append(dict(T_c=2.3 * math.sqrt(2400 / rho), T_c_s=8280 * math.sqrt(2400 / rho),
                                bracket=[8200 * math.sqrt(2400 / rho), 8280 * math.sqrt(2400 / rho)],
                                T_disruption_h=1.9 * math.sqrt(2400 / rho), I1=i1,
                                sqrtJ2=theory.dp_slope(35.0) * i1, rho_bulk_hull=0.6 * rho * 1.375,
                                eta_B_radical=0.59, eta_B_standard=0.58,
                                largest_fragment_fraction=0.7, n_fragments_10=3,
                                fragment_mass_fractions=[0.7, 0.2, 0.05, 0.05][: 2 + int(c > 0)]))
    sweep.write_json_atomic(tmp_path / "sweep.json", dict(kind="spinup", runner=None,
                                                          preset="low", cases=cases))
    for case, r in zip(cases, results):
        sweep.write_json_atomic(sweep.result_path(tmp_path, case), dict(params=case, result=r))
    body = tmp_path / "bodies" / "low"
    body.mkdir(parents=True)
    (body / "report.json").write_text(json.dumps(dict(a1=1060.0, a2=1060.0, a3=954.0)))
    rows = sweep.collect(tmp_path)["rows"]
    cohesionless = next(r for r in rows if r["c"] == 0)
    assert cohesionless["phi"] == pytest.approx(35.0)
    assert cohesionless["T_d@2.4"] == pytest.approx(1.9)
    # Holsapple's limit for that fit at 0.6 x 1.375 x 2400 kg/m^3, for the body's ellipsoid
    w = theory.max_spin(530.0, 530.0, 477.0, 0.6 * 1.375 * 2400.0, cohesionless["phi"],
                        max(cohesionless["C"], 0.0))
    assert cohesionless["T_H@2.4"] == pytest.approx(2 * math.pi / w / 3600.0, rel=1e-9)
    table = (tmp_path / "spinup_cases.md").read_text()
    assert "| 1.980 |" in table and "| 0.590 / 0.580 |" in table and "| 0.700 | 3 |" in table
    for name in ("spinup_Tc_cohesion.png", "spinup_density_scaling.png", "spinup_fragments.png"):
        assert (tmp_path / name).stat().st_size > 5000, name


@pytest.mark.unit
def test_publish_copies_the_record_with_compact_curves_and_collects_it(tmp_path):
    """sweep publish copies sweep.json, the finished results, the bodies' and specimens' reports
    and each curve with the published columns only: every row of the dense start of the shear
    stage, at most PUBLISHED_CURVE_ROWS (+1) of the rest, the last one included; the copy
    collects to the same table as the original."""
    from rubble.drivers import triaxial
    from rubble.drivers.sweep.collect import PUBLISHED_CURVE_COLUMNS, PUBLISHED_CURVE_ROWS

    src, dest = tmp_path / "sw", tmp_path / "record"
    cases = [dict(mu_s=0.5, beta=0.5, c=0.0, sigma3=s3) for s3 in (5e4, 1e5, 2e5)]
    sweep.write_json_atomic(src / "sweep.json", dict(kind="triaxial", runner=None,
                                                     preset="test", cases=cases))
    step = np.concatenate([np.arange(0, 12000, 10), 12000 + 200 * np.arange(3000)]).astype(float)
    e1 = step * 1e-8
    for case in cases:
        i1, sj = cohesionless_failure(case["sigma3"], 40.0)
        d = sweep.result_path(src, case).parent
        d.mkdir(parents=True)
        shear = dict(step=step, time=step * 3.6e-6, eps1=e1, eps2=-e1 / 4, eps3=-e1 / 4,
                     eps_v=e1 / 2, sigma1=case["sigma3"] + 1e8 * e1,
                     sigma2=np.full_like(e1, case["sigma3"]),
                     sigma3=np.full_like(e1, case["sigma3"]), cn=np.full_like(e1, 5.0),
                     packing=np.full_like(e1, 0.62))
        triaxial.write_curve(d / "curve.csv.gz", shear)
        sweep.write_json_atomic(d / "result.json", dict(params=case, result=dict(
            I1=i1, sqrtJ2=sj, E=1e8, nu=0.25, curve="curve.csv.gz")))
    (src / "specimens").mkdir()
    (src / "specimens" / "specimen_tiny.json").write_text(json.dumps(dict(
        packing=0.58, specimen=str(src / "specimens" / "specimen_tiny.in"))))
    (src / "specimens" / "specimen_tiny.in").write_text("read_data specimen_tiny.data\n")
    spec_data = "".join(f"{i} 1 0.012 3000 {i * 1e-3:.6f} 0 0\n" for i in range(1, 3001))
    (src / "specimens" / "specimen_tiny.data").write_text("specimen\n\n" + spec_data)
    agg = sweep.publish(src, dest)
    assert agg["n_results"] == 3 and (dest / "triaxial_table.md").is_file()
    # the record names the specimen file inside itself, not by the path where the sweep ran
    rep = json.loads((dest / "specimens" / "specimen_tiny.json").read_text())
    assert rep == dict(packing=0.58, specimen="specimens/specimen_tiny.in")
    # and carries the specimen itself, compressed; a case of the record copied elsewhere runs
    # on it (unpack_specimen) instead of preparing another
    assert not (dest / "specimens" / "specimen_tiny.data").exists()
    assert (dest / "specimens" / "specimen_tiny.data.gz").stat().st_size < len(spec_data) / 3
    copy = tmp_path / "copy"
    shutil.copytree(dest / "specimens", copy)
    assert sweep.unpack_specimen(copy / "specimen_tiny.in")
    assert (copy / "specimen_tiny.data").read_bytes() == \
        (src / "specimens" / "specimen_tiny.data").read_bytes()
    assert not sweep.unpack_specimen(copy / "specimen_small.in")
    back = triaxial.read_curve(sweep.result_path(dest, cases[0]).parent / "curve.csv.gz")
    assert tuple(back) == tuple(c for c in PUBLISHED_CURVE_COLUMNS if c in back)
    assert "packing" not in back and "time" not in back
    assert np.sum(back["step"] < 12000) == 1200
    assert np.sum(back["step"] >= 12000) <= PUBLISHED_CURVE_ROWS + 1
    assert back["step"][-1] == step[-1]
    # publishing the same cases again gives the same bytes (no time stamp in the gzip header),
    # so a record re-published with one new case changes only in that case and the tables
    first = (sweep.result_path(dest, cases[0]).parent / "curve.csv.gz").read_bytes()
    time.sleep(1.1)
    sweep.publish(src, dest)
    assert (sweep.result_path(dest, cases[0]).parent / "curve.csv.gz").read_bytes() == first
    assert (dest / "triaxial_table.md").read_text() == (sweep.collect(src) and
                                                       (src / "triaxial_table.md").read_text())


@pytest.mark.unit
def test_publishing_part_of_a_records_grid_keeps_the_whole_grid(tmp_path):
    """A sweep run over a subset of a record's grid (another grid file in the record's outdir)
    publishes its cases into the record without shrinking the record's grid: sweep.json keeps
    the record's cases in their order, adds the sweep's new ones, and the table counts the
    cases against the whole grid; a record of another preset is replaced, not merged."""
    src, dest = tmp_path / "sw", tmp_path / "record"
    whole = [dict(mu_s=m, beta=0.5, c=0.0, sigma3=s3) for m in (0.3, 0.5) for s3 in (5e4, 1e5)]
    part = [whole[3], whole[1], dict(mu_s=1.0, beta=0.5, c=0.0, sigma3=5e4)]
    meta = dict(kind="triaxial", runner=None, preset="test")
    sweep.write_json_atomic(dest / "sweep.json", dict(meta, cases=whole))
    sweep.write_json_atomic(src / "sweep.json", dict(meta, cases=part))
    for case in part[:2]:
        i1, sj = cohesionless_failure(case["sigma3"], 40.0)
        sweep.write_json_atomic(sweep.result_path(src, case), dict(params=case, result=dict(
            I1=i1, sqrtJ2=sj, E=1e8, nu=0.25)))
    agg = sweep.publish(src, dest)
    kept = json.loads((dest / "sweep.json").read_text())["cases"]
    assert kept == whole + [part[2]]
    assert agg["n_results"] == 2 and agg["n_cases"] == 5
    # another preset: the sweep's grid replaces the record's
    sweep.write_json_atomic(src / "sweep.json", dict(meta, preset="low", cases=part))
    sweep.publish(src, dest)
    assert json.loads((dest / "sweep.json").read_text())["cases"] == part


@pytest.mark.unit
def test_publish_carries_the_body_and_a_resumed_record_runs_on_it(tmp_path):
    """publish writes each prepared body as body.data.gz (same bytes on every publish) and
    bodies.load_report, on the record copied elsewhere, restores body.data bit for bit, so
    the resumed sweep uses the cached body instead of preparing another."""
    from rubble import bodies

    src, dest = tmp_path / "sw", tmp_path / "record"
    sweep.write_json_atomic(src / "sweep.json", dict(kind="spinup", runner=None, preset="low",
                                                     cases=[]))
    body = src / "bodies" / "low"
    body.mkdir(parents=True)
    lines = "".join(f"{i} 1 {i * 0.5:.6f} 0 0 30.0 1.0\n" for i in range(1, 2001))
    (body / "body.data").write_text("fake body\n\n" + lines)
    rep = dict(n=2000, preset="low", seed=1, eta_B=0.59, r_min=15.0, r_max=45.0,
               semi_axis_a=530.0, kn_factor=2.0, a1=1060.0, a2=1060.0, a3=954.0)
    (body / "report.json").write_text(json.dumps(rep))
    sweep.publish(src, dest)
    packed = dest / "bodies" / "low" / "body.data.gz"
    assert packed.is_file() and packed.stat().st_size < (body / "body.data").stat().st_size / 3
    assert not (dest / "bodies" / "low" / "body.data").exists()
    first = packed.read_bytes()
    time.sleep(1.1)
    sweep.publish(src, dest)
    assert packed.read_bytes() == first
    # the record, copied to a new place, is a cached body again
    resumed = tmp_path / "resumed"
    shutil.copytree(dest, resumed)
    assert bodies.load_report(resumed / "bodies", "low") == rep
    assert (resumed / "bodies" / "low" / "body.data").read_bytes() == \
        (body / "body.data").read_bytes()
    assert bodies.params_current(resumed / "bodies" / "low" / "params.in")


@pytest.mark.unit
def test_publish_parks_an_unfinished_body_preparation(tmp_path):
    """publish packs a body preparation that has not finished (here one in its collapse, and
    another of seed 2 in its settling hold) as bodies/.../prep.tar.gz with the stage's manifest,
    record and the restart file of its next piece, and not its older restart files; the stage
    folders are not copied loose; once the body is finished the packed state goes."""
    from rubble.drivers.sweep.park import unpark_preparation

    src, dest = tmp_path / "sw", tmp_path / "record"
    sweep.write_json_atomic(src / "sweep.json", dict(kind="spinup", runner=None, preset="low",
                                                     cases=[]))
    a = src / "bodies" / "low"
    b = src / "bodies" / "seed2" / "low"
    for d, stage in ((a, "collapse"), (b, "settle")):
        (d / stage / "restart").mkdir(parents=True)
        for step in (3000, 6000):
            (d / stage / "restart" / f"seg.{step}.rst").write_bytes(b"state %d" % step)
        (d / stage / "log.lammps").write_text(f"Reading restart file {d}/{stage}/restart/x\n")
        man = dict(variables={}, nprocs=1, segment=3000, finished=False,
                   pieces=[dict(end_step=st, restart=f"restart/seg.{st}.rst", sizes={})
                           for st in (3000, 6000)])
        (d / stage / "segments.json").write_text(json.dumps(man))
    (b / "report.json").write_text(json.dumps(dict(n=10, preset="low", seed=2)))
    (b / "body.data").write_text("carved\n")
    sweep.publish(src, dest)
    for d, stage in ((dest / "bodies" / "low", "collapse"),
                     (dest / "bodies" / "seed2" / "low", "settle")):
        assert not (d / stage).exists()
        with tarfile.open(d / "prep.tar.gz") as tar:
            names = set(tar.getnames())
            assert {f"{stage}/segments.json", f"{stage}/log.lammps",
                    f"{stage}/restart/seg.6000.rst"} <= names
            assert f"{stage}/restart/seg.3000.rst" not in names
            assert str(src) not in tar.extractfile(f"{stage}/log.lammps").read().decode()
        # unpacked in the record, it is the stage folder again
        assert unpark_preparation(d)
        assert (d / stage / "restart" / "seg.6000.rst").read_bytes() == b"state 6000"
    assert "report.json" in tarfile.open(dest / "bodies/seed2/low/prep.tar.gz").getnames()
    # finished: no packed state any more
    shutil.rmtree(b / "settle")
    (b / "report.json").write_text(json.dumps(dict(n=10, preset="low", seed=2, kn_factor=1.5)))
    sweep.publish(src, dest)
    assert not (dest / "bodies" / "seed2" / "low" / "prep.tar.gz").exists()
    assert (dest / "bodies" / "seed2" / "low" / "body.data.gz").is_file()
    assert (dest / "bodies" / "low" / "prep.tar.gz").is_file()


@pytest.mark.unit
def test_a_carved_body_before_its_first_settling_piece_parks_and_resumes(tmp_path):
    # between the end of the collapse (its folder removed) and the first finished piece of the
    # settling hold (no manifest yet) the carved body is all the state there is: it parks
    # (body, report, params; no stage folder), and prepare() with the same preset, seed, piece
    # length and collapse field goes on with the hold instead of collapsing a new cloud
    import dataclasses

    from rubble import bodies
    from rubble.drivers.sweep.park import (park_preparation, preparation_unfinished,
                                           unpark_preparation)

    p = dataclasses.replace(bodies.PRESETS["tiny"], collapse_gravity=("fmm", 0.8, 1e-3))
    b = tmp_path / "bodies" / "tiny"
    b.mkdir(parents=True)
    rep = dict(preset="tiny", seed=1, prep_segment=p.prep_segment, n=3,
               collapse_gravity=list(p.collapse_gravity))
    (b / "report.json").write_text(json.dumps(rep))
    (b / "body.data").write_text("a carved body\n")
    (b / "params.in").write_text("variable eta_B index 0.6\n")
    assert preparation_unfinished(b)
    info = park_preparation(b, tmp_path / "park" / "prep.tar.gz")
    assert info["packed"] == ["report.json", "params.in", "body.data"]
    dest = tmp_path / "elsewhere" / "tiny"
    dest.mkdir(parents=True)
    shutil.copy(tmp_path / "park" / "prep.tar.gz", dest)
    assert unpark_preparation(dest)
    assert (dest / "body.data").read_text() == "a carved body\n"

    calls = []

    def fake_measure(out, **kw):
        calls.append(Path(out))
        return {"kn_factor": 2.0}

    mp = pytest.MonkeyPatch()
    mp.setattr(bodies, "measure_stiffness", fake_measure)
    mp.setattr(bodies, "collapse_plan", lambda *a, **k: pytest.fail("collapsed a new cloud"))
    try:
        assert bodies.prepare(p, tmp_path / "elsewhere", seed=1) == {"kn_factor": 2.0}
        assert calls == [dest]
        # another collapse field is another preparation: not resumed from this body
        q = dataclasses.replace(p, collapse_gravity=bodies.BodyPreset.collapse_gravity)
        with pytest.raises(pytest.fail.Exception, match="collapsed a new cloud"):
            bodies.prepare(q, tmp_path / "elsewhere", seed=1)
    finally:
        mp.undo()
    rep["kn_factor"] = 2.0
    (b / "report.json").write_text(json.dumps(rep))
    assert not preparation_unfinished(b)


@pytest.mark.unit
def test_park_replays_the_bisection_and_keeps_the_restarts_the_holds_need():
    """replay_bracket, given the verdicts of the first k holds of CriticalPeriod, returns the
    bracket the bisection had after them; _keep_restarts keeps the restart at or next above the
    bracket's stable end and spreads the rest over the bracket, at most `keep`."""
    from rubble.analysis.critical import CriticalPeriod
    from rubble.drivers.sweep.park import _keep_restarts, replay_bracket

    T_true = 8123.4
    cp = CriticalPeriod(tol=60.0, check_bracket=False).compute(lambda T: T < T_true,
                                                              7000.0, 14400.0)
    ladder = cp.ladder
    assert len(ladder) >= 5
    for k in range(len(ladder) + 1):
        lo, hi = replay_bracket(7000.0, 14400.0, dict(ladder[:k]), 60.0)
        # the bracket after k holds, rebuilt from the ladder itself
        want_lo = max([7000.0] + [T for T, c in ladder[:k] if c])
        want_hi = min([14400.0] + [T for T, c in ladder[:k] if not c])
        assert (lo, hi) == (want_lo, want_hi)
    assert replay_bracket(7000.0, 14400.0, dict(ladder), 60.0) == cp.bracket
    periods = [(14400.0 - 50.0 * j, 1000 * j, f"spin.{1000 * j}.rst") for j in range(140)]
    kept = _keep_restarts(periods, 7800.0, 9000.0, keep=4)
    Ts = sorted(T for T, _, _ in kept)
    assert len(kept) == 4 and Ts[-1] == 9000.0 and Ts[0] >= 7800.0
    assert all(7800.0 <= T <= 9000.0 for T in Ts) and len(set(Ts)) == 4
    # holds start from above: a stable end between two files keeps the one next above it
    kept = _keep_restarts(periods, 7800.0, 8975.0, keep=3)
    assert max(T for T, _, _ in kept) == 9000.0
    # few enough files in the bracket: all of them
    assert len(_keep_restarts(periods, 8800.0, 9000.0, keep=10)) == 5


@pytest.mark.lammps
@pytest.mark.slow
def test_a_parked_spinup_case_goes_on_elsewhere_to_the_same_critical_period(tmp_path,
                                                                          tiny_case_reference):
    """A case killed in the middle of its path, published (its state parked in the record,
    the body as body.data.gz), continued from a copy of the record at another place, killed
    again in the middle of a hold, parked again and finished from a third copy reaches the
    same T_c, bracket, ladder and disruption period, to the last digit, as the case run
    without interruption; parked with one restart file only, it reaches T_c within the
    bisection's tolerance twice (a verdict near T_c may go the other way)."""
    from rubble.drivers.sweep import park as P

    grid, ref = tiny_case_reference
    cid = sweep.case_id(sweep.load_grid(grid)["cases"][0])

    def args(out):
        return ["sweep", "run", "--grid", str(grid), "--preset", "test",
                "--outdir", str(out), "-np", "1", "--quiet"]

    def result(out):
        return json.loads((out / "cases" / cid / "result.json").read_text())["result"]

    want = result(ref)
    here = tmp_path / "here"
    shutil.copytree(ref / "bodies", here / "bodies")
    assert _run_until(args(here), tmp_path,
                      lambda: _pieces_running(here / "cases" / cid / "path", 2))
    sweep.publish(here, tmp_path / "rec1", keep_restarts=1000)
    parked = tmp_path / "rec1" / "cases" / cid / P.PARKED
    assert parked.is_file() and not (tmp_path / "rec1" / "cases" / cid / "path").exists()
    assert (tmp_path / "rec1" / "bodies" / "tiny" / "body.data.gz").is_file()
    # no path of the place where it was parked inside the record
    with tarfile.open(parked) as tar:
        texts = [tar.extractfile(m).read() for m in tar.getmembers()
                 if m.name.endswith((".json", ".lammps"))]
    assert texts and not any(str(here).encode() in t for t in texts)
    assert any(b"<outdir>/bodies/tiny/body.data" in t for t in texts)
    there = tmp_path / "there"
    shutil.copytree(tmp_path / "rec1", there)

    def second_hold_running():
        return sum(_pieces_running(h, 1) or (h / "hold.json").is_file()
                   for h in (there / "cases" / cid / "path").glob("hold_*")) >= 2 and \
            any(_pieces_running(h, 1) for h in (there / "cases" / cid / "path").glob("hold_*"))

    assert _run_until(args(there), tmp_path, second_hold_running)
    log = (there / "cases" / cid / "path" / "log.lammps").read_text()
    assert log.count("Reading data file") == 1      # the path went on, it did not start again
    for keep, name in ((1000, "rec2"), (1, "rec3")):
        sweep.publish(there, tmp_path / name, keep_restarts=keep)
        again = tmp_path / f"{name}_run"
        shutil.copytree(tmp_path / name, again)
        r = rubble_cli(args(again), tmp_path)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
        got = result(again)
        with tarfile.open(tmp_path / name / "cases" / cid / P.PARKED) as tar:
            spins = [m for m in tar.getnames() if m.startswith("path/restart/spin.")]
        if keep == 1000:
            for k in ("T_c_s", "bracket", "ladder", "T_disruption_h", "I1", "sqrtJ2"):
                assert got[k] == want[k], k
        else:
            assert len(spins) == 1
            assert got["T_disruption_h"] == want["T_disruption_h"]
            assert abs(got["T_c_s"] - want["T_c_s"]) <= 2 * sweep.SPINUP_PRESETS["test"].tol
    # a finished case leaves no parked state in its record
    sweep.publish(again, tmp_path / "rec3")
    assert not (tmp_path / "rec3" / "cases" / cid / P.PARKED).exists()
