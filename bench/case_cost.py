#!/usr/bin/env python3
"""What a whole spin-up case costs on 1 and on 2 ranks, phase by phase, from the case itself.

A sweep case (``rubble sweep run``, kind spinup) keeps its path as pieces of ``segment`` steps,
each with the wall time it took, the path's restart files (every ``restart_every`` steps) and
its creep-stability holds (``hold_<T>/``). The wall times as run are those of a machine shared
with other runs; this script measures the step itself on the idle machine and on each rank
count side by side, from the case's own states:

- the path's quiet part (gravity refreshed about once every 1,000 steps) from the restart file
  at the middle of ``--quiet-samples`` of its pieces, and every busy piece (those where the
  refreshes came more often than ``--busy`` per 1,000 steps, or alpha_1 fell by more than 1%:
  the settling at the path's start and the failure phase) from the restart files nearest the
  midpoints of ``--per-piece`` equal parts of it (the step grows more costly as the failure
  goes on);
- each hold from the state it started from, with its own variables.

Each sample runs ``--steps`` steps from the restart file (``clock keep``, the deck's chunks of
2,000 steps, as the case ran them) on each of ``--ranks``; the first chunk is left out (the
field's first evaluation, caches). The script prints the ms per step of every sample on each
rank count and their ratio, and the case's cost per phase (path quiet, path busy, holds) as
it ran and as projected on each rank count: each piece's steps times the mean ms per step of
its own samples (busy pieces) or of the nearest quiet sample, each hold's steps times its
own. Run it on the idle machine: the ranks of a sample share the cores with nothing else.

    python bench/case_cost.py --case spin_paper/cases/beta0.5_c0_mu_s0.5_rho_bulk2400_rho_p3300
    python bench/case_cost.py --case DIR --ranks 1 2 --steps 6000 --quiet-samples 2

A hold's later part (a creep or a disruption) can cost more a step than its start; the
projection costs it at the rate of its start, and says how the as-run wall time compares.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
from rubble.drivers import spinup as S  # noqa: E402
from rubble.runtime import run_deck  # noqa: E402

CHUNK = 2000      # in.spinup's chunk: the steps of one LAMMPS run inside a piece


def loops(log: Path):
    """(seconds, steps) of every run of a LAMMPS log."""
    return [(float(a), int(b)) for a, b in
            re.findall(r"Loop time of ([\d.eE+-]+) on \d+ procs for (\d+) steps", log.read_text())]


def run_steps(log: Path) -> int:
    return sum(n for _, n in loops(log))


def local_vars(v: dict, case: Path) -> dict:
    """The case's deck variables, with the body and params files found again by name under the
    sweep's ``bodies/`` when the sweep's directory was moved or copied (its manifests keep the
    absolute paths it ran with)."""
    v = dict(v)
    for k in ("body", "params"):
        if k in v and not Path(v[k]).is_file():
            p = Path(v[k])
            v[k] = str(case.parents[1] / "bodies" / p.parent.name / p.name)
    return v


def sample(variables: dict, restart: Path, steps: int, nprocs: int, work: Path,
           clock: str | None = "keep") -> float:
    """ms per step of ``steps`` steps from ``restart`` on ``nprocs`` ranks, the first chunk left
    out. ``clock`` None keeps the variables' own (a hold starts a new path: ``reset``)."""
    d = work / f"{restart.stem}_np{nprocs}"
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    v = dict(variables, restart_from=str(restart.resolve()), segment=steps, chunk=CHUNK,
             restart_every=10 ** 9, dump_every=10 ** 9)
    if clock is not None:
        v["clock"] = clock
    run_deck(S.deck_path(), v, nprocs=nprocs, cwd=d, log="log.lammps")
    lp = [x for x in loops(d / "log.lammps") if x[1] > 0][1:]
    if not lp:
        raise RuntimeError(f"{d}: fewer than two chunks ran; raise --steps")
    ms = 1e3 * sum(t for t, _ in lp) / sum(n for _, n in lp)
    for f in d.iterdir():
        if f.name != "log.lammps":
            shutil.rmtree(f) if f.is_dir() else f.unlink()
    return ms


def path_pieces(case: Path):
    """The path's pieces: (start, end, wall as run, evaluations per 1,000 steps, alpha_1 drop)."""
    pdir = case / "path"
    man = json.loads((pdir / S.MANIFEST).read_text())
    th = S.read_path(pdir)
    step = th["Step"].astype(np.int64)
    ends = [p["end_step"] for p in man["pieces"]]
    walls = [p.get("wall_s", 0.0) for p in man["pieces"]]
    if man.get("finished"):
        ends.append(int(step.max()))
        walls.append(man.get("final_wall_s", 0.0))
    a0 = float(th["alpha1_0"][-1])
    out, start = [], 0
    for end, wall in zip(ends, walls):
        sel = (step > start) & (step <= end)
        ev = th["grav_evals"][sel] if "grav_evals" in th.keywords else np.zeros(1)
        rate = 1e3 * float(ev.max() - ev.min()) / max(end - start, 1) if sel.any() else 0.0
        drop = (a0 - float(th["alpha1"][sel].min())) / a0 if sel.any() else 0.0
        out.append(dict(start=start, end=end, wall=wall, evals=rate, drop=drop))
        start = end
    return man, out


def holds(case: Path):
    """Each finished hold: its directory, variables, steps, wall as run, start restart file."""
    out = []
    for h in sorted((case / "path").glob("hold_*")):
        verdict, man = h / "hold.json", h / S.MANIFEST
        if not (verdict.is_file() and man.is_file()):
            continue
        rec = json.loads(verdict.read_text())
        m = json.loads(man.read_text())
        start = case / "path" / "restart" / f"spin.{rec['step_from']}.rst"
        out.append(dict(dir=h, T=rec["T_hold"], creeps=rec["creeps"], wall=rec.get("wall_s", 0.0),
                        steps=run_steps(h / "log.lammps"), vars=m["variables"], start=start))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", required=True, help="a spin-up sweep case directory")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=3 * CHUNK, help="steps of each sample")
    ap.add_argument("--quiet-samples", type=int, default=2,
                    help="samples of the path's quiet part (default 2)")
    ap.add_argument("--busy", type=float, default=2.0,
                    help="a piece with more gravity evaluations per 1,000 steps than this, or "
                         "alpha_1 down by more than 1%%, is busy (default 2)")
    ap.add_argument("--per-piece", type=int, default=2,
                    help="samples in each busy piece (default 2)")
    ap.add_argument("--no-holds", action="store_true", help="sample the path only")
    ap.add_argument("--no-path", action="store_true", help="sample the holds only")
    ap.add_argument("--workdir", default=None)
    a = ap.parse_args(argv)

    case = Path(a.case)
    man, pieces = path_pieces(case)
    pv = local_vars(man["variables"], case)
    restarts = S.restart_steps(case / "path")
    for p in pieces:
        p["busy"] = p["evals"] > a.busy or p["drop"] > 0.01
    quiet = [p for p in pieces if not p["busy"]]
    idx = np.linspace(0, len(quiet) - 1, a.quiet_samples + 2)[1:-1] if quiet else []
    picks = [] if a.no_path else ([quiet[int(round(i))] for i in idx]
                                  + [p for p in pieces if p["busy"]])
    work = Path(a.workdir or tempfile.mkdtemp(prefix="case_cost_"))
    work.mkdir(parents=True, exist_ok=True)

    print(f"case {case.name}: {len(pieces)} path pieces ({sum(p['busy'] for p in pieces)} in "
          f"the settling or the failure), {pieces[-1]['end']:,} steps; ranks {a.ranks}, {a.steps} steps "
          f"a sample; work in {work}")

    def at(step):
        """The step of the path's restart file nearest to ``step``."""
        return min(restarts, key=lambda s: abs(s - step)) if restarts else None

    # the samples of each piece: the quiet ones at its middle, a busy piece's at the
    # midpoints of --per-piece equal parts (its cost rises as the failure goes on)
    for p in pieces:
        k = a.per_piece if p["busy"] else 1
        p["samples"] = sorted({at(p["start"] + (j + 0.5) * (p["end"] - p["start"]) / k)
                               for j in range(k)} - {None})
    rates = {}
    print("\n| sample | from step | evals / 1000 as run | " +
          " | ".join(f"ms/step {n} rank(s)" for n in a.ranks) + " | ratio |")
    print("|---|---:|---:|" + "---:|" * len(a.ranks) + "---:|")
    for p in picks:
        for s0 in p["samples"]:
            ms = [sample(pv, restarts[s0], a.steps, n, work) for n in a.ranks]
            rates[s0] = ms
            kind = "path, busy" if p["busy"] else "path, quiet"
            print(f"| {kind} | {s0:,} | {p['evals']:.1f} | "
                  + " | ".join(f"{x:.2f}" for x in ms) + f" | {ms[0] / ms[-1]:.2f} |",
                  flush=True)
    hl = [] if a.no_holds else holds(case)
    for h in hl:
        if not h["start"].is_file():
            print(f"| hold {h['T']:.0f} s | (no restart file {h['start'].name}) |")
            continue
        hv = local_vars(h["vars"], case)
        ms = [sample(hv, h["start"], a.steps, n, work, clock=None) for n in a.ranks]
        h["ms"] = ms
        print(f"| hold {h['T']:.0f} s ({'creeps' if h['creeps'] else 'stable'}) | "
              f"{h['start'].name} | - | " + " | ".join(f"{x:.2f}" for x in ms)
              + f" | {ms[0] / ms[-1]:.2f} |", flush=True)

    # projection: every piece at the mean of its own samples (busy) or the nearest quiet one
    qs = sorted(s0 for p in picks if not p["busy"] for s0 in p["samples"] if s0 in rates)
    proj = {k: np.zeros(len(a.ranks)) for k in ("quiet", "busy", "holds")}
    run = dict(quiet=0.0, busy=0.0, holds=0.0)
    steps = dict(quiet=0, busy=0, holds=0)
    for p in pieces:
        k = "busy" if p["busy"] else "quiet"
        own = [rates[s0] for s0 in p["samples"] if s0 in rates] if p["busy"] else []
        if not own and qs:
            mid = 0.5 * (p["start"] + p["end"])
            own = [rates[min(qs, key=lambda s0: abs(s0 - mid))]]
        if not own:
            continue
        n = p["end"] - p["start"]
        proj[k] += n * np.mean(own, axis=0) / 1e3
        run[k] += p["wall"]
        steps[k] += n
    for h in hl:
        if "ms" in h:
            proj["holds"] += h["steps"] * np.array(h["ms"]) / 1e3
            run["holds"] += h["wall"]
            steps["holds"] += h["steps"]
    print("\n| phase | steps | wall as run (h) | " +
          " | ".join(f"projected, {n} rank(s) (h)" for n in a.ranks) + " |")
    print("|---|---:|---:|" + "---:|" * len(a.ranks))
    for k in ("quiet", "busy", "holds"):
        print(f"| path, {k} |" if k != "holds" else "| holds |", end="")
        print(f" {steps[k]:,} | {run[k] / 3600:.2f} | "
              + " | ".join(f"{x / 3600:.2f}" for x in proj[k]) + " |")
    tot = sum(proj.values())
    print(f"| whole case | {sum(steps.values()):,} | {sum(run.values()) / 3600:.2f} | "
          + " | ".join(f"{x / 3600:.2f}" for x in tot) + " |")
    if not man.get("finished"):
        print("\n(the path is not finished: the table covers its pieces so far)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
