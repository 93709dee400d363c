"""``rubble sweep status``: where each case of a sweep or record stands, read from the files the
sweep writes (result.json, error.txt, a path's manifest and thermo, its holds, a parked case's
tar), on a sweep folder built here by hand, so every figure it reports is known."""

from __future__ import annotations

import io
import json
import tarfile

import pytest

from rubble import cli
from rubble.drivers.sweep import case_id, format_status, last_thermo_row, sweep_status

pytestmark = pytest.mark.unit

KEYS = ["Step", "v_t", "v_T", "v_alpha1", "v_released"]


def thermo(rows, keys=KEYS) -> str:
    """YAML thermo as LAMMPS writes it (keywords, data, rows with a trailing comma)."""
    out = ["---", "keywords: [" + ", ".join(f"'{k}'" for k in keys) + ", ]", "data:"]
    out += ["  - [" + ", ".join(f"{v:.10g}" for v in r) + ", ]" for r in rows]
    return "\n".join(out + ["..."]) + "\n"


def spin_case(mu, c):
    return dict(mu_s=mu, beta=0.5, c=c, rho_bulk=2400.0, rho_p=3300.0)


def test_last_thermo_row_skips_a_row_cut_by_a_kill():
    text = thermo([[0, 0.0, 14400.0, 0.9, 0], [500, 50.0, 14000.0, 0.899, 0]])
    text += "keywords: ['Step', 'v_T', ]\ndata:\n  - [1000, 13000, ]\n  - [1500, 12"
    row = last_thermo_row(text)
    assert row == {"Step": 1000.0, "T": 13000.0}
    assert last_thermo_row("no thermo here\n") is None


def test_status_of_every_kind_of_case(tmp_path, capsys):
    out = tmp_path / "spin"
    cases = [spin_case(0.5, 0.0), spin_case(0.5, 100.0), spin_case(0.5, 200.0),
             spin_case(0.5, 400.0), spin_case(1.0, 0.0)]
    (out / "cases").mkdir(parents=True)
    (out / "sweep.json").write_text(json.dumps(dict(kind="spinup", preset="low", cases=cases,
                                                    runner="x:y")))
    d = [out / "cases" / case_id(c) for c in cases]
    # 0: finished in 1000 s
    d[0].mkdir()
    (d[0] / "result.json").write_text(json.dumps(dict(
        params=cases[0], wall_seconds=1000.0,
        result=dict(T_c=2.5, bracket=[9000.0, 9100.0], T_disruption_h=2.06))))
    # 1: part-way: two finished pieces of the path (to step 2000, 300 s), a piece killed at
    # step 2500 (its log only); the path has not disrupted
    p = d[1] / "path"
    p.mkdir(parents=True)
    (p / "segments.json").write_text(json.dumps(dict(
        pieces=[dict(end_step=1000, wall_s=100.0), dict(end_step=2000, wall_s=200.0)],
        finished=False)))
    (p / "log.lammps").write_text(thermo([[0, 0.0, 14400.0, 0.9, 0],
                                          [2000, 200.0, 12600.0, 0.8995, 0]]))
    (p / "log.piece.lammps").write_text(thermo([[2000, 200.0, 12600.0, 0.8995, 0],
                                                [2500, 250.0, 10800.0, 0.8990, 0]]))
    # 2: path done (disrupted at 7200 s), one hold finished (stable, 50 s), one under way
    p = d[2] / "path"
    p.mkdir(parents=True)
    (p / "segments.json").write_text(json.dumps(dict(
        pieces=[dict(end_step=1000, wall_s=100.0)], finished=True, final_wall_s=60.0)))
    (p / "summary.json").write_text(json.dumps(dict(released=True, T_disruption_s=7200.0)))
    (p / "log.lammps").write_text(thermo([[0, 0.0, 14400.0, 0.9, 0],
                                          [1500, 150.0, 7200.0, 0.7, 1]]))
    (p / "hold_9000.0").mkdir()
    (p / "hold_9000.0" / "hold.json").write_text(json.dumps(dict(T_hold=9000.0, creeps=False,
                                                                 wall_s=50.0)))
    (p / "hold_8000.0").mkdir()
    (p / "hold_8000.0" / "segments.json").write_text(json.dumps(dict(pieces=[],
                                                                     finished=False)))
    # 3: parked into a record at step 3000 (400 s of pieces), one hold that creeps (40 s)
    d[3].mkdir()
    with tarfile.open(d[3] / "parked.tar.gz", "w:gz") as tar:
        def add(name, text):
            data = text.encode()
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
        add("parked.json", "{}")
        add("path/log.lammps", thermo([[3000, 300.0, 9500.0, 0.897, 0]]))
        add("path/segments.json", json.dumps(dict(pieces=[dict(end_step=3000, wall_s=400.0)],
                                                  finished=False)))
        add("path/hold_9200.0/hold.json", json.dumps(dict(T_hold=9200.0, creeps=True,
                                                          wall_s=40.0)))
    # 4: failed
    d[4].mkdir()
    (d[4] / "error.txt").write_text("Traceback ...\nRuntimeError: the body did not disrupt\n")

    st = sweep_status(out)
    by = {c["case"]: c for c in st["cases"]}
    s = [by[case_id(c)] for c in cases]
    assert [x["state"] for x in s] == ["finished", "started", "started", "parked", "failed"]
    assert st["counts"] == {"finished": 1, "started": 2, "parked": 1, "failed": 1}
    assert s[0]["T_c_h"] == 2.5 and s[0]["bracket"] == [9000.0, 9100.0]
    assert s[1]["steps"] == 2000 and s[1]["pieces"] == 2 and s[1]["wall_s"] == 300.0
    assert s[1]["step_now"] == 2500 and s[1]["T_now_h"] == pytest.approx(3.0)
    assert s[1]["alpha1_now"] == pytest.approx(0.899) and not s[1]["path_finished"]
    assert s[2]["path_finished"] and s[2]["T_disruption_h"] == pytest.approx(2.0)
    assert s[2]["holds"] == [(9000.0, False, 50.0)] and s[2]["holds_running"] == [8000.0]
    assert s[2]["wall_s"] == pytest.approx(100.0 + 60.0 + 50.0)
    assert s[3]["steps"] == 3000 and s[3]["T_now_h"] == pytest.approx(9500.0 / 3600.0)
    assert s[3]["holds"] == [(9200.0, True, 40.0)] and s[3]["wall_s"] == 440.0
    assert "did not disrupt" in s[4]["error"]
    # four cases left at the finished one's 1000 s, less the 300 + 210 + 440 s already spent
    assert st["projected_s"] == pytest.approx(4 * 1000.0 - 950.0)

    text = format_status(st, "spin")
    assert "1 finished, 2 started, 1 parked, 1 failed" in text
    assert "T_c 2.500 h (9000, 9100] s" in text
    assert "interrupted at step 2,500" in text
    assert "9000 s stable" in text and "hold at 8000 s under way" in text
    assert "9200 s creeps" in text

    # the command prints the same table
    sys_argv = ["sweep", "status", "--outdir", str(out)]
    args = cli.build_parser().parse_args(sys_argv)
    assert args.func(args) == 0
    assert "1 finished, 2 started" in capsys.readouterr().out


def test_status_of_a_triaxial_sweep_and_of_a_folder_that_is_none(tmp_path):
    out = tmp_path / "tri"
    cases = [dict(mu_s=0.5, beta=0.5, c=0.0, sigma3=s) for s in (5e4, 1e5, 2e5)]
    (out / "cases" / case_id(cases[0])).mkdir(parents=True)
    (out / "cases" / case_id(cases[0]) / "result.json").write_text(json.dumps(dict(
        wall_seconds=600.0, result=dict(q_peak=2.0e5, E=1.1e8, nu=0.22))))
    (out / "cases" / case_id(cases[1])).mkdir()
    (out / "sweep.json").write_text(json.dumps(dict(kind="triaxial", preset="paper",
                                                    cases=cases)))
    st = sweep_status(out)
    assert [c["state"] for c in st["cases"]] == ["finished", "started", "not started"]
    assert st["projected_s"] == pytest.approx(2 * 600.0)
    text = format_status(st)
    assert "q_peak 200.0 kPa, E 110.0 MPa, nu 0.220" in text
    with pytest.raises(FileNotFoundError, match="not a sweep directory"):
        sweep_status(tmp_path)
    # on the command line: one error line
    args = cli.build_parser().parse_args(["sweep", "status", "--outdir", str(tmp_path)])
    with pytest.raises(cli.UserError, match="no sweep.json"):
        args.func(args)
