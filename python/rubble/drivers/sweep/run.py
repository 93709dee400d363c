"""Running a sweep: its cases several at a time on this machine, or one SLURM array task a case.

Every finished case writes ``<outdir>/cases/<case-id>/result.json`` atomically (write to a
temporary file, then rename), so an interrupted sweep restarted with the same command skips the
finished cases and redoes only the rest; a case that fails leaves ``error.txt`` in its directory
(removed when the case later succeeds).
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import json
import os
import shlex
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Callable, List, Optional, Sequence

from .cases import PRESETS
from .grid import case_id, validate_cases

__all__ = ["RUNNERS", "check_sweep", "resolve_runner", "write_json_atomic", "result_path",
           "run_case", "Progress", "run_sweep", "write_slurm"]

# the runners of the two kinds; sweep.json records them by these names
RUNNERS = {
    "triaxial": "rubble.drivers.sweep:triaxial_case",
    "spinup": "rubble.drivers.sweep:spinup_case",
}


def resolve_runner(spec: str) -> Callable:
    mod, _, fn = spec.partition(":")
    if not fn:
        raise ValueError(f"runner {spec!r} must be 'module:function'")
    return getattr(importlib.import_module(mod), fn)


def check_sweep(kind: str, cases: Sequence[dict], preset: str, nprocs: int,
                runner: Optional[str] = None) -> str:
    """Everything about a sweep that can be wrong before it starts: the cases
    (:func:`rubble.drivers.sweep.grid.validate_cases`), the preset, the ranks per case, and
    that the runner imports. Returns the runner (``module:function``)."""
    validate_cases(kind, cases, runner)
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {PRESETS}, got {preset!r}")
    if int(nprocs) < 1:
        raise ValueError(f"MPI ranks per case (-np) must be >= 1, got {nprocs}")
    runner = runner or RUNNERS[kind]
    try:
        resolve_runner(runner)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"runner {runner!r} cannot be loaded: {e}") from None
    return runner


def write_json_atomic(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, indent=1, sort_keys=True)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def result_path(outdir: Path, params: dict) -> Path:
    return outdir / "cases" / case_id(params) / "result.json"


def run_case(runner: str, params: dict, preset: str, outdir: Path, nprocs: int) -> dict:
    """Run one case unless its result exists; returns the result (with timing)."""
    rp = result_path(outdir, params)
    if rp.exists():
        return json.loads(rp.read_text())
    work = rp.parent
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    res = resolve_runner(runner)(dict(params), preset, work, nprocs)
    # a case resumed after a kill reports the wall time of all its parts when it knows it
    wall = res.get("wall_total_s") if isinstance(res, dict) else None
    out = dict(params=params, preset=preset, result=res, nprocs=nprocs,
               wall_seconds=float(wall) if wall else time.time() - t0)
    write_json_atomic(rp, out)
    # the error of an earlier attempt no longer describes this case
    (work / "error.txt").unlink(missing_ok=True)
    return out


class Progress:
    """A plain progress bar on stderr (no dependency): done/total, elapsed, ETA."""

    def __init__(self, total: int, label: str = "sweep", stream=sys.stderr):
        self.total, self.label, self.stream = total, label, stream
        self.done = 0
        self.t0 = time.time()

    def step(self, n: int = 1, note: str = "") -> None:
        self.done += n
        el = time.time() - self.t0
        eta = el / self.done * (self.total - self.done) if self.done else float("nan")
        width = 30
        fill = int(width * self.done / max(self.total, 1))
        bar = "#" * fill + "." * (width - fill)
        self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total} "
                          f"{el:6.0f} s elapsed, ETA {eta:6.0f} s {note[:40]:<40}")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_sweep(kind: str, cases: Sequence[dict], outdir: Path, preset: str = "test",
              jobs: int = 1, nprocs: int = 1, runner: Optional[str] = None,
              progress: bool = True) -> List[dict]:
    """Run every case not yet finished, ``jobs`` at a time, each on ``nprocs`` MPI ranks.

    Returns the results of all cases (finished earlier or now). A failing case is reported and
    recorded in ``<case>/error.txt``; the others go on, and the sweep raises at the end.
    """
    runner = check_sweep(kind, cases, preset, nprocs, runner)
    if jobs < 1:
        raise ValueError(f"cases at a time (-j) must be >= 1, got {jobs}")
    outdir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(outdir / "sweep.json", dict(kind=kind, runner=runner, preset=preset,
                                                  cases=list(cases)))
    todo = [c for c in cases if not result_path(outdir, c).exists()]
    bar = Progress(len(cases), label=f"{kind} sweep") if progress else None
    if bar:
        bar.step(len(cases) - len(todo), "(finished earlier)")
    failures = []
    with cf.ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futs = {pool.submit(run_case, runner, c, preset, outdir, nprocs): c for c in todo}
        for fut in cf.as_completed(futs):
            c = futs[fut]
            try:
                fut.result()
                note = case_id(c)
            except Exception as e:  # noqa: BLE001 - recorded per case, re-raised below
                err = result_path(outdir, c).parent / "error.txt"
                err.write_text("".join(traceback.format_exception(e)))
                failures.append((c, e))
                note = f"FAILED {case_id(c)}"
            if bar:
                bar.step(1, note)
    if failures:
        names = ", ".join(case_id(c) for c, _ in failures)
        raise RuntimeError(f"{len(failures)} case(s) failed (see their error.txt): {names}")
    return [json.loads(result_path(outdir, c).read_text()) for c in cases]


# ----------------------------------------------------------------------------- SLURM


def write_slurm(kind: str, cases: Sequence[dict], outdir: Path, preset: str, nprocs: int,
                runner: Optional[str] = None, time_limit: str = "24:00:00",
                extra: Sequence[str] = ()) -> Path:
    """Write ``sweep.sbatch``: one array task a case, each on ``nprocs`` tasks.

    The tasks run ``rubble sweep case`` with the same decks as a local sweep. LAMMPS is started
    as ``$RUBBLE_MPIRUN $RUBBLE_LMP`` (defaults ``srun`` and ``lmp``: the site LAMMPS with the
    plugin on ``LAMMPS_PLUGIN_PATH``).
    """
    runner = check_sweep(kind, cases, preset, nprocs, runner)
    outdir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(outdir / "sweep.json", dict(kind=kind, runner=runner, preset=preset,
                                                  cases=list(cases)))
    lines = [
        "#!/bin/bash",
        f"#SBATCH --job-name=rubble-{kind}",
        f"#SBATCH --array=0-{len(cases) - 1}",
        f"#SBATCH --ntasks={nprocs}",
        f"#SBATCH --time={time_limit}",
        f"#SBATCH --output={outdir}/slurm-%A_%a.out",
        *[f"#SBATCH {e}" for e in extra],
        "",
        "# finished cases are skipped, so the array can be resubmitted as it is",
        'export RUBBLE_MPIRUN="${RUBBLE_MPIRUN:-srun}"',
        'export RUBBLE_LMP="${RUBBLE_LMP:-lmp}"',
        f"rubble sweep case --sweep {shlex.quote(str(outdir / 'sweep.json'))} "
        f"--index $SLURM_ARRAY_TASK_ID -np {nprocs}",
        "",
    ]
    path = outdir / "sweep.sbatch"
    path.write_text("\n".join(lines))
    return path
