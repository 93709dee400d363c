"""Carry an unfinished spin-up case, or an unfinished body preparation, to another machine:
``parked.tar.gz`` in the case's record, ``prep.tar.gz`` in the body's folder (the end of this
module).

A paper-resolution case runs for longer than one job (or one session on a machine that does not
keep its disk). Its own restart files let it resume where it was killed on the same disk
(:func:`rubble.drivers.spinup.run_segments`); :func:`park` packs what the case needs to resume
elsewhere into one file of its record, and :func:`unpark` puts it back in place before the case
runs again. What is packed, from ``<case>/path``:

- the manifests and records: ``segments.json``, ``summary.json`` (a finished path), the path's
  whole thermo record ``log.lammps`` (the periods of its restart files are read from it);
- the last frame of ``atoms.dump`` (what the case reads of it: the fragments after disruption),
  with the manifest's sizes set to the cut file (the path's ``contacts.dump`` is left out: the
  case does not read it, and a path that goes on starts a new one);
- the restart file the next piece of an unfinished path starts from;
- of the path's restart files (``restart/spin.*.rst``, from which the holds start), those the
  remaining holds can start from: the bisection of T_c is replayed from the finished holds'
  verdicts to its present bracket (lo, hi], and the restart files with a period in [lo, hi'] are
  kept, hi' the shortest restart period >= hi, thinned to at most ``keep`` spread evenly over
  that range; the longest period of the path (the stable end of the first bracket) is recorded
  as ``T_stable_s`` in the parked ``summary.json``, since thinning may drop its file;
- every finished hold: ``hold.json``, its manifest and thermo record, and for the shortest
  stable hold so far the last frame of its dumps (the RVE stresses of the critical state are
  read from it). An unfinished hold is left out and runs again from its start.

A hold whose period has no restart file left next above it starts from the next one above that
and spins down to its period at the path's rate (:func:`rubble.drivers.spinup.hold`), as every
hold does from its own restart file: the same procedure, a few more steps. With every restart it
needs kept (``keep`` at least the number in the range), the resumed case computes the very same
steps as an uninterrupted one. Absolute paths in the records and logs (the body, the restart
files) are packed with ``<outdir>`` in place of the sweep's output directory (no path of the
machine that parked them), and :func:`unpark` puts the new output directory there.
"""

from __future__ import annotations

import io
import json
import math
import re
import shutil
import tarfile
from pathlib import Path
from typing import Dict, List, Optional

from ...io import gzip_writer

PARKED = "parked.tar.gz"
ROOT_FILE = "parked.json"
# what stands for the sweep's output directory in the packed records (no path of the machine
# that parked them): unpark puts the new output directory in its place
ROOT_TOKEN = "<outdir>"

__all__ = ["PARKED", "park", "unpark", "cut_to_last_frame", "replay_bracket", "PREP_PARKED",
           "park_preparation", "unpark_preparation", "preparation_unfinished"]


def cut_to_last_frame(path: Path) -> bytes:
    """The last frame of a LAMMPS text dump (the bytes from its last ``ITEM: TIMESTEP``)."""
    data = Path(path).read_bytes()
    k = data.rfind(b"ITEM: TIMESTEP")
    return data[k:] if k >= 0 else b""


def replay_bracket(T_creep: float, T_stable: float, verdicts: Dict[float, bool],
                   tol: float) -> tuple:
    """The bracket (lo, hi) the bisection of :class:`rubble.analysis.critical.CriticalPeriod`
    has reached with the holds in ``verdicts`` (period -> creeps): the same midpoints in the
    same order, stopped at the first one not yet held (or at the tolerance)."""
    lo, hi = float(T_creep), float(T_stable)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        hit = [c for T, c in verdicts.items() if math.isclose(T, mid, rel_tol=0, abs_tol=1e-6)]
        if not hit:
            break
        if hit[0]:
            lo = mid
        else:
            hi = mid
    return lo, hi


def _keep_restarts(periods: List[tuple], lo: float, hi: float, keep: int) -> List[tuple]:
    """Of ``(T, step, file)`` (unreleased restarts of the path), those in [lo, hi'] with hi' the
    shortest period >= hi, at most ``keep`` of them spread evenly over the range (hi' always)."""
    above = [p for p in periods if p[0] >= hi]
    top = min(above)[0] if above else max(p[0] for p in periods)
    cand = sorted((p for p in periods if lo <= p[0] <= top), reverse=True)
    if len(cand) <= keep:
        return cand
    chosen = {cand[0][1]: cand[0]}
    for j in range(1, keep):
        target = top - j * (top - lo) / (keep - 1)
        # the nearest file at or above the target period (holds start from above)
        at = [p for p in cand if p[0] >= target and p[1] not in chosen]
        if at:
            p = min(at)
            chosen[p[1]] = p
    return sorted(chosen.values(), reverse=True)


def _add(tar: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size = len(data)
    info.mtime = 0
    info.mode = 0o644
    tar.addfile(info, io.BytesIO(data))


def _scrub_log(data: bytes, root: str, token: str) -> bytes:
    """A LAMMPS log without paths of this machine: ``root`` replaced by ``token``, and the
    plugin's folder that LAMMPS names when it loads it."""
    data = data.replace(root.encode(), token.encode())
    return re.sub(rb"^(Loaded \d+ plugins? from ).*$", rb"\1<plugin folder>", data, flags=re.M)


def _extract_checked(src: Path, dest: Path) -> None:
    """Unpack the tar ``src`` into ``dest``, refusing anything but plain files below it."""
    with tarfile.open(src, "r:gz") as tar:
        for m in tar.getmembers():
            if not m.isfile() or m.name.startswith("/") or ".." in Path(m.name).parts:
                raise ValueError(f"{src}: unexpected member {m.name}")
        tar.extractall(dest, **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))


def _add_run(tar: tarfile.TarFile, rundir: Path, prefix: str, root: str, dumps=("atoms.dump",),
             summary_extra: Optional[dict] = None) -> None:
    """A run directory's records, thermo and the last frame of the dumps in ``dumps`` (the
    manifest's sizes set to what is packed; a dump left out starts afresh if the run goes on)."""
    from .. import spinup as S

    sizes = {}
    for name in S.PIECE_FILES:
        f = rundir / name
        if not f.is_file() or (name.endswith(".dump") and name not in dumps):
            continue
        if name.endswith(".lammps"):
            data = _scrub_log(f.read_bytes(), root, ROOT_TOKEN + "/")
        else:
            data = cut_to_last_frame(f)
        sizes[name] = len(data)
        _add(tar, f"{prefix}/{name}", data)
    man_path = rundir / S.MANIFEST
    if man_path.is_file():
        man = json.loads(man_path.read_text())
        if man.get("finished"):
            man["final_sizes"] = sizes
        elif man["pieces"]:
            man["pieces"][-1]["sizes"] = sizes
        _add(tar, f"{prefix}/{S.MANIFEST}",
             json.dumps(man, indent=2).replace(root, ROOT_TOKEN + "/").encode())
    for name in ("summary.json", "hold.json"):
        f = rundir / name
        if f.is_file():
            rec = json.loads(f.read_text())
            if name == "summary.json":
                rec.update(summary_extra or {})
            _add(tar, f"{prefix}/{name}",
                 json.dumps(rec, indent=2).replace(root, ROOT_TOKEN + "/").encode())


def park(case_dir: Path, dest: Path, tol: float, keep: int = 4) -> Optional[dict]:
    """Pack the resume state of the unfinished spin-up case in ``case_dir`` into ``dest``
    (a ``.tar.gz``; the same state packs to the same bytes). Returns what was packed (restart
    periods kept, bracket, sizes), or None when the case has not started its path."""
    from .. import spinup as S

    case_dir, dest = Path(case_dir), Path(dest)
    pdir = case_dir / "path"
    man_path = pdir / S.MANIFEST
    if not man_path.is_file() or not (pdir / "log.lammps").is_file():
        return None
    man = json.loads(man_path.read_text())
    summ = json.loads((pdir / "summary.json").read_text()) if (pdir / "summary.json").is_file() \
        else None
    periods = [(T, step, f) for T, step, f, released in S.restart_periods(pdir) if not released]
    holds = {}
    for h in sorted(pdir.glob("hold_*/hold.json")):
        rec = json.loads(h.read_text())
        holds[float(rec["T_hold"])] = (bool(rec["creeps"]), h.parent)
    T_stable = (summ or {}).get("T_stable_s") or (max(p[0] for p in periods) if periods else None)
    if summ is not None and summ.get("released") and T_stable:
        lo, hi = replay_bracket(summ["T_disruption_s"], T_stable,
                                {T: c for T, (c, _) in holds.items()}, tol)
    else:     # the path goes on: every period above its present one may be held
        lo = min(p[0] for p in periods) if periods else 0.0
        hi = T_stable or math.inf
    kept = _keep_restarts(periods, lo, hi, keep) if periods else []
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.tmp")
    with gzip_writer(tmp) as gz, \
            tarfile.open(fileobj=gz, mode="w", format=tarfile.PAX_FORMAT) as tar:
        root = str(case_dir.resolve().parents[1]) + "/"
        _add(tar, ROOT_FILE, json.dumps(dict(root=ROOT_TOKEN), indent=1).encode())
        _add_run(tar, pdir, "path", root,
                 summary_extra=dict(T_stable_s=T_stable) if summ is not None else None)
        if not man.get("finished") and man["pieces"]:
            seg = man["pieces"][-1]["restart"]
            _add(tar, f"path/{seg}", (pdir / seg).read_bytes())
        for _T, _step, f in sorted(kept):
            _add(tar, f"path/restart/{f.name}", f.read_bytes())
        # the RVE stresses are read from the last frame of the shortest stable hold: only the
        # present one keeps its dumps (a later, shorter stable hold writes its own)
        stable = [T for T, (c, _) in holds.items() if not c]
        for T, (_creeps, hdir) in sorted(holds.items()):
            keep_dumps = ("atoms.dump", "contacts.dump") if stable and T == min(stable) else ()
            _add_run(tar, hdir, f"path/{hdir.name}", root, dumps=keep_dumps)
    tmp.replace(dest)
    return dict(bracket=[lo, hi], restart_periods=[T for T, _, _ in sorted(kept)],
                holds=len(holds), path_finished=bool(man.get("finished")),
                bytes=dest.stat().st_size)


def unpark(case_dir: Path, src: Optional[Path] = None) -> bool:
    """Unpack ``parked.tar.gz`` (or ``src``) into ``case_dir`` unless the case's path is there
    already; the records' absolute paths are rewritten from the parking machine's output
    directory to this one. Returns True when it unpacked."""
    case_dir = Path(case_dir)
    src = Path(src) if src else case_dir / PARKED
    if not src.is_file() or (case_dir / "path").exists():
        return False
    new_root = str(case_dir.resolve().parents[1])
    tmp = case_dir / ".unpark"
    shutil.rmtree(tmp, ignore_errors=True)
    _extract_checked(src, tmp)
    old_root = json.loads((tmp / ROOT_FILE).read_text())["root"]
    for f in list((tmp / "path").rglob("*.json")) + list((tmp / "path").rglob("*.lammps")):
        text = f.read_text()
        if old_root + "/" in text:
            f.write_text(text.replace(old_root + "/", new_root + "/"))
    (tmp / "path").replace(case_dir / "path")
    shutil.rmtree(tmp)
    return True


# ---------------------------------------------------------------------- body preparations

PREP_PARKED = "prep.tar.gz"
PREP_STAGES = ("collapse", "settle")


def _body_finished(bdir: Path) -> bool:
    """The body's preparation has ended: its report holds the measured k_N factor."""
    rep = Path(bdir) / "report.json"
    return rep.is_file() and "kn_factor" in json.loads(rep.read_text())


def preparation_unfinished(bdir: Path) -> bool:
    """True when ``bdir`` (``bodies/<preset>``) holds a body preparation that has started one
    of its resumable stages (:func:`rubble.bodies.prepare`), or has carved its body and not
    yet finished a piece of the settling hold, and has not finished."""
    from .. import spinup as S

    bdir = Path(bdir)
    started = any((bdir / s / S.MANIFEST).is_file() for s in PREP_STAGES)
    carved = (bdir / "body.data").is_file() and (bdir / "report.json").is_file()
    return (started or carved) and not _body_finished(bdir)


def park_preparation(bdir: Path, dest: Path) -> Optional[dict]:
    """Pack the resume state of an unfinished body preparation in ``bdir`` into ``dest`` (a
    ``.tar.gz``, the same state to the same bytes): the carved body and its report if the
    collapse is done (``body.data``, ``report.json``, ``params.in``; ``collapsed.dump`` if the
    body is not carved yet), and of each stage folder started (``collapse/``, ``settle/``) its
    manifest, thermo record, dumps and the restart file its next piece starts from. The stage
    folders name their files relative to themselves, so they resume wherever they are
    unpacked; machine paths in the logs are replaced by ``<bodies>``. Returns what was packed, or
    None when there is nothing unfinished to pack."""
    from .. import spinup as S

    bdir, dest = Path(bdir), Path(dest)
    if not preparation_unfinished(bdir):
        return None
    root = str(bdir.resolve())
    packed = []
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.tmp")
    with gzip_writer(tmp) as gz, \
            tarfile.open(fileobj=gz, mode="w", format=tarfile.PAX_FORMAT) as tar:
        for name in ("report.json", "params.in", "body.data", "collapsed.dump"):
            if name == "collapsed.dump" and (bdir / "body.data").is_file():
                continue
            if (bdir / name).is_file():
                _add(tar, name, (bdir / name).read_bytes())
                packed.append(name)
        for stage in PREP_STAGES:
            d = bdir / stage
            man_path = d / S.MANIFEST
            if not man_path.is_file():
                continue
            man = json.loads(man_path.read_text())
            _add(tar, f"{stage}/{S.MANIFEST}", man_path.read_bytes())
            for name in S.PIECE_FILES:
                if (d / name).is_file():
                    data = (d / name).read_bytes()
                    if name.endswith(".lammps"):
                        data = _scrub_log(data, root, "<bodies>")
                        data = re.sub(rb"(read_restart |Reading restart file ).*?/restart/",
                                      rb"\1<stage>/restart/", data)
                    _add(tar, f"{stage}/{name}", data)
            if not man.get("finished") and man["pieces"]:
                seg = man["pieces"][-1]["restart"]
                _add(tar, f"{stage}/{seg}", (d / seg).read_bytes())
            packed.append(f"{stage}: {len(man['pieces'])} pieces"
                          + (", finished" if man.get("finished") else ""))
    tmp.replace(dest)
    return dict(packed=packed, bytes=dest.stat().st_size)


def unpark_preparation(bdir: Path) -> bool:
    """Unpack ``bdir/prep.tar.gz`` (:func:`park_preparation`) unless a stage folder is there
    already or the body is finished; returns True when it unpacked."""
    bdir = Path(bdir)
    src = bdir / PREP_PARKED
    if not src.is_file() or any((bdir / s).exists() for s in PREP_STAGES) \
            or _body_finished(bdir):
        return False
    _extract_checked(src, bdir)
    return True
