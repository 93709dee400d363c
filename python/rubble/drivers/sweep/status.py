"""Where a sweep stands, without running anything: ``rubble sweep status --outdir DIR``.

A sweep of the paper preset runs over several sessions or jobs. Before going on (or when
deciding what to give the next cores), one wants to see, per case, whether it has finished, is
part-way (and how far), was parked into a record, failed, or has not started, and what the
finished ones cost. This module reads only the files the sweep writes:

- a finished case: ``cases/<id>/result.json`` (its wall time; T_c and bracket, or q_peak and E);
- a failed one: ``cases/<id>/error.txt`` (its last line);
- a spin-up case part-way: ``cases/<id>/path/segments.json`` (pieces, steps, wall time of the
  finished pieces) and the last complete thermo row of the path's log (the piece under way
  first: its period T and alpha_1), then its holds (``path/hold_<T>/hold.json``: the period and
  the verdict of each finished hold; a hold folder without one is under way);
- a spin-up case parked into a record (``cases/<id>/parked.tar.gz``, ``rubble sweep publish``):
  the same, read from the packed files;
- a triaxial case part-way: its folder exists without a result (a triaxial case reruns from its
  start when interrupted).

The projected remaining time is the mean wall time of the finished cases times the cases not
finished, less the wall time the unfinished ones have already spent: a rough figure, as cases
differ (the cohesive spin-up cases and the low-friction triaxial ones take longer).
"""

from __future__ import annotations

import ast
import json
import re
import tarfile
from pathlib import Path
from typing import Dict, Optional

from .grid import case_id
from .park import PARKED
from .run import result_path

__all__ = ["sweep_status", "format_status", "last_thermo_row"]

# how much of the end of a log is read for its last thermo row (in.spinup repeats its
# keywords line at every run of a chunk: a few hundred rows at most between two of them)
_TAIL_BYTES = 1 << 18


def last_thermo_row(text: str) -> Optional[Dict[str, float]]:
    """The last complete row of LAMMPS YAML thermo output in ``text`` (``thermo_style yaml``),
    by keyword (``v_`` prefixes removed), or None when the text holds none."""
    keys = None
    row = None
    for line in text.splitlines():
        if line.startswith("keywords:"):
            try:
                keys = [str(k) for k in ast.literal_eval(line[len("keywords:"):].strip())]
            except (SyntaxError, ValueError):
                keys = None
        elif keys and line.startswith("  - [") and line.rstrip().endswith("]"):
            vals = [v.strip() for v in line.strip()[3:-1].split(",")]
            vals = [v for v in vals if v]
            if len(vals) == len(keys):
                try:
                    row = {(k[2:] if k.startswith("v_") else k): float(v)
                           for k, v in zip(keys, vals)}
                except ValueError:
                    continue
    return row


def _tail(path: Path) -> str:
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(max(0, size - _TAIL_BYTES))
        return fh.read().decode("utf-8", "replace")


def _path_state(files: Dict[str, bytes]) -> dict:
    """Progress of a spin-up case from its path's files (name relative to ``path/`` -> bytes):
    ``segments.json``, ``summary.json``, the logs, ``hold_*/hold.json`` and ``hold_*/...``."""
    out: dict = dict(steps=0, pieces=0, wall_s=0.0, path_finished=False)
    man = json.loads(files["segments.json"]) if "segments.json" in files else None
    if man is not None:
        pieces = man.get("pieces", [])
        out.update(pieces=len(pieces), steps=pieces[-1]["end_step"] if pieces else 0,
                   wall_s=sum(p.get("wall_s", 0.0) for p in pieces)
                   + man.get("final_wall_s", 0.0),
                   path_finished=bool(man.get("finished")))
    row = None
    # the piece under way is ahead of the combined log (which holds only finished pieces)
    for name in ("log.piece.lammps", "log.lammps"):
        if name in files and (man is None or not man.get("finished") or name == "log.lammps"):
            row = last_thermo_row(files[name].decode("utf-8", "replace"))
            if row is not None:
                break
    if row is not None:
        out.update(step_now=int(row.get("Step", 0)), T_now_h=row.get("T", 0.0) / 3600.0,
                   alpha1_now=row.get("alpha1"), released=bool(row.get("released", 0) >= 0.5))
    if "summary.json" in files:
        s = json.loads(files["summary.json"])
        if s.get("released"):
            out["T_disruption_h"] = s["T_disruption_s"] / 3600.0
    holds, running = [], []
    for name in sorted(files):
        m = re.fullmatch(r"(hold_[0-9.]+)/hold\.json", name)
        if m:
            rec = json.loads(files[name])
            holds.append((float(rec["T_hold"]), bool(rec["creeps"]), rec.get("wall_s", 0.0)))
    done = {f"hold_{T:.1f}" for T, _, _ in holds}
    for name in sorted(files):
        m = re.fullmatch(r"(hold_[0-9.]+)/segments\.json", name)
        if m and m.group(1) not in done:
            running.append(float(m.group(1)[5:]))
    out.update(holds=sorted(holds), holds_running=running,
               wall_s=out["wall_s"] + sum(w for _, _, w in holds))
    return out


def _live_files(pdir: Path) -> Dict[str, bytes]:
    files: Dict[str, bytes] = {}
    for name in ("segments.json", "summary.json"):
        if (pdir / name).is_file():
            files[name] = (pdir / name).read_bytes()
    for name in ("log.piece.lammps", "log.lammps"):
        if (pdir / name).is_file():
            files[name] = _tail(pdir / name).encode()
    for h in pdir.glob("hold_*"):
        for name in ("hold.json", "segments.json"):
            if (h / name).is_file():
                files[f"{h.name}/{name}"] = (h / name).read_bytes()
    return files


def _parked_files(tar_path: Path) -> Dict[str, bytes]:
    files: Dict[str, bytes] = {}
    with tarfile.open(tar_path, "r:gz") as tar:
        for m in tar:
            if not m.isfile() or not m.name.startswith("path/"):
                continue
            name = m.name[len("path/"):]
            if name in ("segments.json", "summary.json") or \
                    re.fullmatch(r"hold_[0-9.]+/(hold|segments)\.json", name):
                files[name] = tar.extractfile(m).read()
            elif name == "log.lammps":
                files[name] = tar.extractfile(m).read()[-_TAIL_BYTES:]
    return files


def _case_state(outdir: Path, kind: str, params: dict) -> dict:
    cdir = result_path(outdir, params).parent
    st: dict = dict(case=case_id(params), params=params)
    rp = cdir / "result.json"
    if rp.is_file():
        rec = json.loads(rp.read_text())
        res = rec.get("result", {})
        st.update(state="finished", wall_s=float(rec.get("wall_seconds", 0.0)))
        if kind == "spinup":
            st.update(T_c_h=res.get("T_c"), bracket=res.get("bracket"),
                      T_disruption_h=res.get("T_disruption_h"))
        else:
            st.update(q_peak=res.get("q_peak"), E=res.get("E"), nu=res.get("nu"))
        return st
    if kind == "spinup" and (cdir / "path" / "segments.json").is_file():
        st.update(state="started", **_path_state(_live_files(cdir / "path")))
    elif kind == "spinup" and (cdir / PARKED).is_file():
        st.update(state="parked", **_path_state(_parked_files(cdir / PARKED)))
    elif cdir.is_dir():
        st.update(state="started", wall_s=0.0)
    else:
        st.update(state="not started", wall_s=0.0)
    err = cdir / "error.txt"
    if err.is_file():
        lines = [x for x in err.read_text().splitlines() if x.strip()]
        st.update(state="failed", error=lines[-1] if lines else "")
    return st


def sweep_status(outdir: Path) -> dict:
    """The state of every case of the sweep (or record) in ``outdir``, in grid order, and totals:
    ``{kind, preset, cases: [...], counts: {state: n}, wall_finished_s, projected_s}``."""
    outdir = Path(outdir)
    meta_path = outdir / "sweep.json"
    if not meta_path.is_file():
        raise FileNotFoundError(f"{meta_path}: not a sweep directory (no sweep.json; "
                                "'rubble sweep run' writes it)")
    meta = json.loads(meta_path.read_text())
    kind = meta["kind"]
    cases = [_case_state(outdir, kind, c) for c in meta["cases"]]
    counts: Dict[str, int] = {}
    for c in cases:
        counts[c["state"]] = counts.get(c["state"], 0) + 1
    fin = [c["wall_s"] for c in cases if c["state"] == "finished"]
    spent = sum(c.get("wall_s", 0.0) for c in cases if c["state"] != "finished")
    left = len(cases) - len(fin)
    projected = max(0.0, sum(fin) / len(fin) * left - spent) if fin and left else \
        (0.0 if not left else None)
    return dict(kind=kind, preset=meta.get("preset", ""), cases=cases, counts=counts,
                n_cases=len(cases), wall_finished_s=float(sum(fin)), wall_unfinished_s=spent,
                projected_s=projected)


def _hours(s: float) -> str:
    return f"{s / 3600:.2f} h" if s >= 3600 else f"{s / 60:.0f} min"


def _progress(c: dict, kind: str) -> str:
    if c["state"] == "finished":
        if kind == "spinup":
            b = c.get("bracket") or []
            br = f" ({b[0]:.0f}, {b[1]:.0f}] s" if len(b) == 2 else ""
            td = c.get("T_disruption_h")
            return (f"T_c {c['T_c_h']:.3f} h{br}" if c.get("T_c_h") is not None else "") + \
                (f"; disruption {td:.3f} h" if td is not None else "")
        q, E = c.get("q_peak"), c.get("E")
        return (f"q_peak {q / 1e3:.1f} kPa" if q is not None else "") + \
            (f", E {E / 1e6:.1f} MPa" if E is not None else "") + \
            (f", nu {c['nu']:.3f}" if c.get("nu") is not None else "")
    if c["state"] == "failed":
        return c.get("error", "")[:100]
    if c["state"] in ("started", "parked") and "steps" in c:
        parts = []
        if c["path_finished"]:
            td = c.get("T_disruption_h")
            parts.append("path done" + (f", disrupted at {td:.3f} h" if td is not None else ""))
        else:
            now = c.get("step_now", c["steps"])
            txt = f"path: {c['pieces']} pieces to step {c['steps']:,}"
            if now > c["steps"]:     # the piece under way, or killed (it reruns from its start)
                txt += f"; the next piece under way or interrupted at step {now:,}"
            if "T_now_h" in c:
                txt += f", T {c['T_now_h']:.3f} h, alpha_1 {c['alpha1_now']:.4f}"
                if c.get("released"):
                    txt += ", released"
            parts.append(txt)
        if c["holds"]:
            parts.append(f"{len(c['holds'])} holds: " + ", ".join(
                f"{T:.0f} s {'creeps' if cr else 'stable'}" for T, cr, _ in c["holds"]))
        for T in c["holds_running"]:
            parts.append(f"hold at {T:.0f} s under way")
        return "; ".join(parts)
    if c["state"] == "started":
        return "started (a triaxial case reruns from its start)" if kind == "triaxial" else \
            "started"
    return ""


def format_status(st: dict, outdir: str = "") -> str:
    """A Markdown table of :func:`sweep_status`'s cases and a line of totals."""
    kind = st["kind"]
    order = ("finished", "started", "parked", "failed", "not started")
    counts = ", ".join(f"{st['counts'][k]} {k}" for k in order if k in st["counts"])
    lines = [f"{kind} sweep {outdir} (preset {st['preset'] or '?'}): {st['n_cases']} cases, "
             f"{counts}", "", "| case | state | progress | wall |", "|---|---|---|---:|"]
    for c in st["cases"]:
        w = c.get("wall_s", 0.0)
        lines.append(f"| {c['case']} | {c['state']} | {_progress(c, kind)} | "
                     f"{_hours(w) if w else ''} |")
    lines.append("")
    nf = st["counts"].get("finished", 0)
    tail = f"finished: {nf} cases in {_hours(st['wall_finished_s'])}"
    if nf:
        tail += f" ({_hours(st['wall_finished_s'] / nf)} a case)"
    if st["wall_unfinished_s"]:
        tail += f"; unfinished cases have run {_hours(st['wall_unfinished_s'])}"
    if st["projected_s"] is not None and st["projected_s"] > 0:
        tail += (f"; left at the finished cases' mean: about {_hours(st['projected_s'])} "
                 "of one case-runner")
    lines.append(tail)
    return "\n".join(lines)
