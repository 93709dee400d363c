"""Spin-up study driver: prepare bodies, run the spin-up deck, find T_c by creep holds.

Command line (``rubble spinup --help``, defined in :mod:`rubble.cli`)::

    rubble spinup prepare --preset demo --bodies bodies -np 2
    rubble spinup run --preset demo --outdir runs/demo -v rate 0.2 -v c 0 -np 2
    rubble spinup critical --outdir runs/demo --T-creep 9000 --T-stable 11000 --tol 120 -np 2

``run`` prepares the body first when ``bodies/<preset>`` does not hold one yet, runs
``inputs/spinup/in.spinup`` in ``--outdir`` and prints the period at global disruption.
``critical`` holds the body at a ladder of periods, each hold restarting from the restart file
saved on that run's path at the nearest longer period (spin down to the trial period at the path's
rate, then hold), and bisects between "creeps" and "stable" (:mod:`rubble.analysis.critical`).
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import time
from pathlib import Path
from typing import Dict, List, Mapping, Optional

import numpy as np

from .. import bodies
from ..io import ThermoRun, concat_thermo, read_thermo_yaml
from ..runtime import deck_path as runtime_deck_path, run_deck

__all__ = ["deck_path", "ensure_body", "run_spinup", "failure_figures", "read_path",
           "unprefixed", "summary",
           "restart_steps", "restart_periods", "longest_restart_period",
           "hold"]

def deck_path(name: str = "in.spinup") -> Path:
    """A deck of the spin-up study (:func:`rubble.runtime.deck_path`)."""
    return runtime_deck_path("spinup", name)


def ensure_body(preset: str, bodies_dir: Path, nprocs: int = 1, seed: Optional[int] = None,
                force: bool = False, log=print, prep_segment: Optional[int] = None,
                collapse_gravity: Optional[tuple] = None) -> dict:
    """Prepare the body of ``preset`` unless ``bodies_dir/<preset>`` already holds one (of
    ``seed``, when given; None takes the cached body of any seed, or prepares seed 1).

    A preparation killed part-way (its collapse or its settling hold) continues from its last
    piece when this is called again. ``prep_segment`` overrides the preset's piece length
    (:class:`rubble.bodies.BodyPreset`; 0: one run per stage), ``collapse_gravity`` its
    (mode, theta, tol) of the gravity field during the collapse."""
    # a preparation parked on another machine (prep.tar.gz) goes on from its packed state
    from .sweep.park import unpark_preparation

    if unpark_preparation(Path(bodies_dir) / preset):
        log(f"[spinup] {Path(bodies_dir) / preset}: unpacked the parked preparation")
    rep = None if force else bodies.load_report(bodies_dir, preset)
    if rep is not None and (seed is None or rep.get("seed", seed) == seed):
        if "kn_factor" not in rep:    # prepared before the settled overlap was measured
            rep = bodies.measure_stiffness(bodies_dir / preset, nprocs=nprocs, log=log)
        log(f"[spinup] using the cached body {bodies_dir / preset} ({rep['n']} particles, "
            f"eta_B {rep['eta_B']:.3f}, CN {rep['cn']:.2f}, kn_factor {rep['kn_factor']:.3f})")
        return rep
    p = bodies.PRESETS[preset]
    if prep_segment is not None:
        p = dataclasses.replace(p, prep_segment=int(prep_segment))
    if collapse_gravity is not None:
        mode, theta, tol = collapse_gravity
        p = dataclasses.replace(p, collapse_gravity=(str(mode), float(theta), float(tol)))
    return bodies.prepare(p, bodies_dir, seed=1 if seed is None else seed, nprocs=nprocs,
                          log=log)


# steps per piece of a segmented run (run_segments) when the caller gives none: 50 runs of 2,000
SEGMENT_STEPS = 100_000
# the files a piece writes and the combined files they are appended to
PIECE_FILES = {"log.lammps": "log.piece.lammps", "atoms.dump": "atoms.piece.dump",
               "contacts.dump": "contacts.piece.dump"}
MANIFEST = "segments.json"


def run_spinup(outdir: Path, preset: str = "demo", bodies_dir: Optional[Path] = None,
               variables: Optional[Mapping[str, object]] = None, nprocs: int = 1,
               screen: bool = False, log=print, segment: int = SEGMENT_STEPS) -> dict:
    """Prepare (or load) the body and run ``in.spinup`` in ``outdir``; return :func:`summary`.

    The path runs in pieces of ``segment`` steps (:func:`run_segments`), so the same call after
    a kill continues from the last finished piece and ends in the same state as an uninterrupted
    run; a finished path (``summary.json`` written for the same variables) is returned as it is.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    bodies_dir = Path(bodies_dir) if bodies_dir else outdir.parent / "bodies"
    ensure_body(preset, bodies_dir, nprocs=nprocs, log=log)
    v = dict(body=str((bodies_dir / preset / "body.data").resolve()),
             params=str((bodies_dir / preset / "params.in").resolve()))
    v.update({k: str(x) for k, x in (variables or {}).items()})
    done = outdir / "summary.json"
    if done.is_file():
        s = json.loads(done.read_text())
        if s.get("variables") == v and s.get("nprocs", nprocs) == nprocs:
            log(f"[spinup] {outdir}: the path is finished (summary.json)")
            return s
    log(f"[spinup] running {deck_path()} in {outdir} on {nprocs} rank(s)")
    wall = run_segments(outdir, v, nprocs=nprocs, segment=segment, screen=screen, log=log)
    s = summary(outdir)
    s["wall_time_s"] = wall
    s["variables"] = v
    s["nprocs"] = nprocs
    s["segment"] = segment
    write_json_atomic(done, s)
    return s


def write_json_atomic(path: Path, data) -> None:
    """Write JSON to a temporary file, then rename it over ``path`` (never half a file)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, path)


def _append_piece(src: Path, dst: Path, skip_step: Optional[int]) -> None:
    """Append a piece's file to the combined one. A dump piece that starts with a frame at
    ``skip_step`` (the step it restarted from, whose frame the previous piece wrote) loses it."""
    with open(src, "rb") as fin, open(dst, "ab") as fout:
        if skip_step is not None and src.suffix == ".dump":
            head = fin.readline()
            if head.startswith(b"ITEM: TIMESTEP"):
                step = int(fin.readline())
                if step == skip_step:
                    for line in fin:           # skip to the next frame
                        if line.startswith(b"ITEM: TIMESTEP"):
                            fout.write(line)
                            break
                else:
                    fout.write(head + f"{step}\n".encode())
            else:
                fout.write(head)
        shutil.copyfileobj(fin, fout, 1 << 20)
        fout.flush()
        os.fsync(fout.fileno())
    src.unlink()


def run_segments(rundir: Path, variables: Mapping[str, object], nprocs: int = 1,
                 segment: int = SEGMENT_STEPS, screen: bool = False, log=print,
                 deck: Optional[Path] = None, prefix: str = "spinup",
                 stale: str = "error") -> float:
    """Run ``in.spinup`` in ``rundir`` as a chain of pieces of ``segment`` steps, resumably.

    ``deck`` and ``prefix`` name another deck that follows the same protocol (variables
    ``segment`` and ``restart_from``; a piece writes ``restart/seg.<step>.rst`` and prints
    ``<prefix>: segment ends at step N``, the last one ``<prefix>: done at step N``), as
    ``inputs/spinup/in.prepare`` does for the collapse of a body. A ``rundir`` that holds a run
    with other variables, ranks or piece length is an error (``stale="error"``) or is emptied and
    run afresh (``stale="restart"``: a scratch directory, such as a body's collapse).

    Each piece is one LAMMPS run that starts from the restart file the previous piece wrote at
    its end (``restart/seg.<step>.rst``, ``clock keep``; the first piece starts as
    ``variables`` say: from the body, or from their ``restart_from``) and stops after the chunk
    that reaches ``segment`` steps, or at the end of the path. Its log and dumps go to files of
    its own, which are appended to ``log.lammps``, ``atoms.dump`` and ``contacts.dump`` only when
    the piece has finished; ``segments.json`` then records the piece (its end step and restart
    file, and the sizes of the combined files). Called again after a kill, it truncates the
    combined files to the last recorded piece and reruns from its restart file: a piece always
    starts from the same file with the same commands, so a resumed run computes the very same
    steps as an uninterrupted one. Each piece's wall time is recorded with it; returns the
    wall time of all the pieces of the run, over every call that ran some of them (s).
    """
    rundir = Path(rundir)
    rundir.mkdir(parents=True, exist_ok=True)
    v = {k: str(x) for k, x in variables.items()}
    key = dict(variables=v, nprocs=nprocs, segment=int(segment))
    man_path = rundir / MANIFEST
    man = json.loads(man_path.read_text()) if man_path.is_file() else None
    if man is not None and {k: man.get(k) for k in key} != key:
        if stale != "restart":
            raise ValueError(f"{rundir} holds a run with other variables, ranks or segment "
                             f"length ({man_path}); remove the directory or use another one")
        shutil.rmtree(rundir)
        rundir.mkdir(parents=True)
        man = None
    if man is None:
        man = dict(key, pieces=[], finished=False)
    pieces = man["pieces"]
    # the combined files as the last finished piece left them
    sizes = man["final_sizes"] if man["finished"] else pieces[-1]["sizes"] if pieces else {}
    for name in PIECE_FILES:
        f = rundir / name
        if name in sizes:
            with open(f, "r+b") as fh:
                fh.truncate(sizes[name])
        else:
            f.unlink(missing_ok=True)
    while not man["finished"]:
        pv = dict(v, segment=int(segment), atoms_dump=PIECE_FILES["atoms.dump"],
                  contacts_dump=PIECE_FILES["contacts.dump"])
        start = None
        if pieces:
            start = pieces[-1]["end_step"]
            pv.update(restart_from=str((rundir / pieces[-1]["restart"]).resolve()), clock="keep")
            log(f"[{prefix}] {rundir}: piece {len(pieces) + 1} from step {start}")
        t0 = time.time()
        run_deck(deck or deck_path(), pv, nprocs=nprocs, cwd=rundir,
                 log=PIECE_FILES["log.lammps"], screen=screen)
        wall = time.time() - t0
        text = (rundir / PIECE_FILES["log.lammps"]).read_text()
        ends = re.findall(rf"^{prefix}: segment ends at step (\d+)", text, re.M)
        finished = re.search(rf"^{prefix}: done at step", text, re.M) is not None
        if not ends and not finished:
            raise RuntimeError(f"{rundir / PIECE_FILES['log.lammps']}: the piece ended without "
                               "'segment ends' or 'done'")
        for name, piece in PIECE_FILES.items():
            if (rundir / piece).is_file():
                _append_piece(rundir / piece, rundir / name, start)
        sizes = {n: (rundir / n).stat().st_size for n in PIECE_FILES if (rundir / n).is_file()}
        if finished:
            man["finished"] = True
            man["final_sizes"] = sizes
            man["final_wall_s"] = wall
        else:
            end = int(ends[-1])
            pieces.append(dict(end_step=end, restart=f"restart/seg.{end}.rst", sizes=sizes,
                               wall_s=wall))
            # the piece before the previous one is no longer needed to resume
            if len(pieces) > 2:
                (rundir / pieces[-3]["restart"]).unlink(missing_ok=True)
        write_json_atomic(man_path, man)
    # (pieces recorded before the wall times were kept count as 0)
    return sum(p.get("wall_s", 0.0) for p in pieces) + man.get("final_wall_s", 0.0)


def failure_figures(rundir: Path, s: Optional[dict] = None) -> List[Path]:
    """The body in the last frame of a run, in two projections coloured by each sphere's speed
    relative to the frame spinning at the release rate (``after_failure.png``), and the
    cumulative mass distribution of its friends-of-friends fragments (``fragments.png``,
    rubble.analysis.fragments). Returns the files written."""
    import math

    from ..analysis.fragments import Fragments
    from ..analysis.plots import cumulative_mass
    from ..demo import plot_after_failure
    from ..io import read_dump

    rundir = Path(rundir)
    s = summary(rundir) if s is None else s
    fr = read_dump(rundir / "atoms.dump")[-1]
    omega = 2.0 * math.pi / s["T_disruption_s"] if s.get("released") else 0.0
    out = [rundir / "after_failure.png", rundir / "fragments.png"]
    plot_after_failure(fr, out[0], omega)
    fg = Fragments().compute(fr.columns_of("x", "y", "z"), np.asarray(fr["radius"]),
                             np.asarray(fr["mass"]), fr.columns_of("vx", "vy", "vz"))
    cumulative_mass([fg], [f"step {fr.timestep}: {fg.n_fragments} fragments, largest "
                           f"{fg.largest_mass_fraction:.3f} of the mass"], path=str(out[1]))
    return out


def read_path(rundir: Path, log: str = "log.lammps") -> ThermoRun:
    """The whole YAML thermo record of a run, its columns by the names the deck gave them.

    in.spinup names the entries of the fix spinup vector (``variable alpha1 equal f_spin[7]``,
    ...) and writes them as ``v_<name>``; here they are ``<name>`` (``t``, ``T``, ``alpha1``,
    ``T_release``, ...), next to ``Step``, ``c_ke``, ``f_grav``, ``Atoms``.
    """
    runs = read_thermo_yaml(Path(rundir) / log)
    if not runs:
        raise ValueError(f"no YAML thermo output in {Path(rundir) / log}")
    th = concat_thermo(runs)
    if any(k.startswith("f_spin[") for k in th.keywords):
        raise ValueError(f"{Path(rundir) / log} was written by an older in.spinup (unnamed "
                         "f_spin[i] columns): run it again with the current deck")
    return ThermoRun([unprefixed(k) for k in th.keywords], th.data)


def unprefixed(keyword: str) -> str:
    """A thermo column named by the deck: ``v_alpha1`` -> ``alpha1``; others unchanged."""
    return keyword[2:] if keyword.startswith("v_") else keyword


def summary(rundir: Path) -> dict:
    """Period at disruption and the path's end points, from the thermo of a run."""
    th = read_path(rundir)
    rel = th["released"] > 0.5
    out = dict(steps=int(th["Step"][-1]), t_end_s=float(th["t"][-1]),
               alpha1_initial=float(th["alpha1_0"][-1]), alpha1_end=float(th["alpha1"][-1]),
               released=bool(rel.any()))
    if rel.any():
        k = int(np.argmax(rel))
        out.update(T_disruption_s=float(th["T_release"][k]),
                   T_disruption_h=float(th["T_release"][k]) / 3600.0,
                   t_disruption_s=float(th["t"][k]), step_disruption=int(th["Step"][k]))
    return out


def restart_steps(rundir: Path) -> Dict[int, Path]:
    """Restart files of a run's path, by step."""
    out = {}
    for f in (Path(rundir) / "restart").glob("spin.*.rst"):
        m = re.fullmatch(r"spin\.(\d+)\.rst", f.name)
        if m:
            out[int(m.group(1))] = f
    return dict(sorted(out.items()))


def restart_periods(rundir: Path, th: Optional[ThermoRun] = None) -> List[tuple]:
    """``(T, step, file, released)`` of every restart file of a path whose step is in its
    thermo record: the period then, and whether the body had been released."""
    th = read_path(rundir) if th is None else th
    steps = np.asarray(th["Step"], dtype=int)
    out = []
    for step, f in restart_steps(rundir).items():
        k = np.nonzero(steps == step)[0]
        if len(k):
            out.append((float(th["T"][k[0]]), step, f, bool(th["released"][k[0]] >= 0.5)))
    return out


def longest_restart_period(rundir: Path) -> float:
    """The longest period at which the path wrote a restart file: the stable end of a T_c
    bracket, since holds restart from the path and can only shorten the period from there (the
    path's first period when it wrote none)."""
    th = read_path(rundir)
    periods = [T for T, _, _, _ in restart_periods(rundir, th)]
    return max(periods) if periods else float(th["T"][0])


def hold_dir(rundir: Path, T_hold: float) -> Path:
    """The directory of the hold at ``T_hold`` (s) of the path in ``rundir``, by default name."""
    return Path(rundir) / f"hold_{T_hold:.1f}"


# the variables of a hold that name the restart file it starts from (and follow from it)
HOLD_START_KEYS = ("restart_from", "T_start", "t_max")


def _hold_key(rec: Mapping) -> dict:
    """What identifies a hold's verdict: its variables but those of :data:`HOLD_START_KEYS`,
    the hold time, the creep threshold, the ranks."""
    v = {k: x for k, x in (rec.get("variables") or {}).items() if k not in HOLD_START_KEYS}
    return dict(variables=v, hold_time=rec.get("hold_time"), rtol=rec.get("rtol"),
                nprocs=rec.get("nprocs"))


def hold(rundir: Path, T_hold: float, hold_time: float, nprocs: int = 1,
         variables: Optional[Mapping[str, object]] = None, rtol: float = 2e-3,
         log=print, segment: int = SEGMENT_STEPS, name: Optional[str] = None) -> bool:
    """One creep-stability hold at ``T_hold``; True when the body creeps.

    Restarts from the path's restart file at the nearest period >= T_hold written before
    disruption, spins down to ``T_hold`` at the path's rate, holds for ``hold_time`` seconds and
    applies :func:`rubble.analysis.critical.creeps` to alpha_1 over the second half of the hold.
    A hold in which the body disrupts creeps. The hold runs in pieces (:func:`run_segments`) in
    ``rundir/hold_<T>`` (or ``rundir/<name>``, to keep the holds of another hold length or
    threshold apart), and its verdict is kept there (``hold.json``): the same call after a kill
    continues the hold, and after the hold has finished returns its verdict without running.
    """
    from ..analysis.critical import creeps

    rundir = Path(rundir)
    base = json.loads((rundir / "summary.json").read_text())["variables"]
    cand = [(T, step, f) for T, step, f, released in restart_periods(rundir)
            if not released and T >= T_hold]
    if not cand:
        raise ValueError(f"no restart of {rundir} before disruption at a period >= {T_hold} s")
    T_k, step, f = min(cand)
    hdir = rundir / name if name else hold_dir(rundir, T_hold)
    hdir.mkdir(exist_ok=True)
    v = dict(base)
    v.update(restart_from=str(f.resolve()), T_start=f"{T_k:.12g}", settle=0,
             hold=f"{T_hold:.12g}", clock="reset", release=0.5)
    rate = float(v.get("rate", 0.1))
    v["t_max"] = f"{(T_k - T_hold) / rate + hold_time:.6g}"
    v["restart_every"] = 10 ** 9
    v.update({k: str(x) for k, x in (variables or {}).items()})
    verdict = hdir / "hold.json"
    key = dict(variables={k: str(x) for k, x in v.items()}, hold_time=float(hold_time),
               rtol=float(rtol), nprocs=nprocs)
    if verdict.is_file():
        rec = json.loads(verdict.read_text())
        # the same hold, whichever restart file of the path it started from (a parked case
        # may keep only some of them: rubble.drivers.sweep.park)
        if _hold_key(rec) == _hold_key(key):
            return bool(rec["creeps"])
    log(f"[critical] hold at T = {T_hold:.1f} s from step {step} (T = {T_k:.1f} s) for "
        f"{hold_time:.0f} s")
    wall = run_segments(hdir, v, nprocs=nprocs, segment=segment, log=log)
    h = read_path(hdir)
    if (h["released"] > 0.5).any():
        result = True
    else:
        t_begin = (T_k - T_hold) / rate
        sel = h["t"] >= t_begin
        result = creeps(h["t"][sel], {"alpha1": h["alpha1"][sel]}, rtol=rtol, window=0.5)
    write_json_atomic(verdict, dict(key, creeps=bool(result), T_hold=T_hold, T_from=T_k,
                                    step_from=step, wall_s=wall))
    return result
