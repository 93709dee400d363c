"""Readers for LAMMPS output: YAML thermo blocks and text dumps (``dump custom``, ``dump local``).

Dump frames are streamed one at a time with numpy; the number of atoms or entries may change
from frame to frame (particles lost to debris deletion, contacts opening and closing).
"""

from __future__ import annotations

import gzip
import io as _io
import os
import shutil
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Dict, Iterator, List, Optional

import numpy as np
import yaml


# ----------------------------------------------------------------------------- thermo (YAML)


@dataclass
class ThermoRun:
    """One ``run`` worth of thermo output written with ``thermo_modify line yaml``.

    Attributes
    ----------
    keywords : list of str
        Column names as LAMMPS wrote them (``Step``, ``c_gr[1]``, ``v_T``, ...).
    data : ndarray, shape (nrows, ncols)
    """

    keywords: List[str]
    data: np.ndarray

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            return self.data[:, self.keywords.index(key)]
        except ValueError:
            raise KeyError(f"thermo keyword {key!r} not in {self.keywords}") from None

    def __len__(self) -> int:
        return self.data.shape[0]


@contextmanager
def gzip_writer(path: os.PathLike | str):
    """A binary gzip stream into ``path`` with no file name and time stamp in its header, so
    that the same content always compresses to the same bytes (records in git)."""
    with open(path, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", filename="",
                                                 mtime=0) as gz:
        yield gz


def gzip_file(src: os.PathLike | str, dest: os.PathLike | str) -> None:
    """Compress the file ``src`` into ``dest`` (:func:`gzip_writer`: the same bytes each time)."""
    with open(src, "rb") as fin, gzip_writer(dest) as gz:
        shutil.copyfileobj(fin, gz)


def gunzip_file(src: os.PathLike | str, dest: os.PathLike | str) -> None:
    """Decompress ``src`` into ``dest`` through a temporary file beside it, renamed at the end
    (never half a file under ``dest``'s name)."""
    dest = os.fspath(dest)
    tmp = os.path.join(os.path.dirname(dest) or ".", f".{os.path.basename(dest)}.tmp")
    with gzip.open(src, "rb") as fin, open(tmp, "wb") as fout:
        shutil.copyfileobj(fin, fout)
    os.replace(tmp, dest)


def _open_text(path: os.PathLike | str):
    path = os.fspath(path)
    if path.endswith(".gz"):
        return _io.TextIOWrapper(gzip.open(path, "rb"))
    return open(path, "r")


def read_thermo_yaml(path: os.PathLike | str) -> List[ThermoRun]:
    """Read every YAML thermo block of a LAMMPS log (or screen capture).

    LAMMPS writes each run's thermo output as a YAML document between ``---`` and ``...``
    lines, interleaved with ordinary log text. Each document becomes a :class:`ThermoRun`.

    Parameters
    ----------
    path : path
        Log file written with ``thermo_style ...`` and ``thermo_modify line yaml``.

    Returns
    -------
    list of ThermoRun
        One per run, in file order (runs without thermo rows are skipped).
    """
    runs: List[ThermoRun] = []
    block: Optional[List[str]] = None
    with _open_text(path) as fh:
        for line in fh:
            s = line.rstrip("\n")
            if block is None:
                if s.strip() == "---":
                    block = []
                continue
            if s.strip() == "...":
                doc = yaml.safe_load("\n".join(block)) if block else None
                block = None
                if isinstance(doc, dict) and "keywords" in doc:
                    rows = doc.get("data") or []
                    if rows:
                        arr = np.array(rows, dtype=float)
                        runs.append(ThermoRun(list(doc["keywords"]), arr))
                continue
            # LAMMPS may print warnings inside a thermo block; keep only YAML lines.
            if s.startswith(("keywords:", "data:", "  - ", "- ", "#")) or s.startswith("  "):
                block.append(s)
    return runs


def concat_thermo(runs: List[ThermoRun]) -> ThermoRun:
    """Join consecutive runs with the same keywords (rows repeated at run boundaries are kept once)."""
    if not runs:
        raise ValueError("no thermo runs to join")
    keys = runs[0].keywords
    parts = []
    last_step = None
    for r in runs:
        if r.keywords != keys:
            raise ValueError(f"thermo keywords differ between runs: {keys} vs {r.keywords}")
        d = r.data
        if last_step is not None and "Step" in keys and len(d) and d[0, keys.index("Step")] == last_step:
            d = d[1:]
        parts.append(d)
        if len(r.data) and "Step" in keys:
            last_step = r.data[-1, keys.index("Step")]
    return ThermoRun(list(keys), np.vstack(parts))


# ----------------------------------------------------------------------------- dumps


@dataclass
class DumpFrame:
    """One snapshot of a text dump.

    Attributes
    ----------
    timestep : int
    kind : str
        ``"atoms"`` for ``dump custom``/``atom``, ``"entries"`` for ``dump local``.
    box : ndarray, shape (3, 2) or (3, 3)
        Box bounds as written (``lo hi`` per dimension, plus the tilt factor for triclinic boxes).
    boundary : str
        The boundary flags after ``BOX BOUNDS`` (e.g. ``ff ff ff``).
    columns : list of str
    data : ndarray, shape (n, ncols)
        Rows sorted by ``id`` for atom dumps that have an ``id`` column.
    """

    timestep: int
    kind: str
    box: np.ndarray
    boundary: str
    columns: List[str]
    data: np.ndarray
    _index: Dict[str, int] = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self._index = {c: k for k, c in enumerate(self.columns)}

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            return self.data[:, self._index[key]]
        except KeyError:
            raise KeyError(f"column {key!r} not in dump columns {self.columns}") from None

    def __contains__(self, key: str) -> bool:
        return key in self._index

    def __len__(self) -> int:
        return self.data.shape[0]

    def columns_of(self, *keys: str) -> np.ndarray:
        """Columns ``keys`` stacked as an (n, len(keys)) array."""
        return self.data[:, [self._index[k] for k in keys]]


def _read_block(fh, n: int, ncols: int) -> np.ndarray:
    if n == 0:
        return np.empty((0, ncols))
    lines = [fh.readline() for _ in range(n)]
    if not lines[-1]:
        raise ValueError("dump file ends inside a frame (truncated write?)")
    arr = np.array(" ".join(lines).split(), dtype=float)
    if arr.size != n * ncols:
        raise ValueError(f"dump frame has {arr.size} values, expected {n} x {ncols}")
    return arr.reshape(n, ncols)


def iter_dump(path: os.PathLike | str, sort: bool = True) -> Iterator[DumpFrame]:
    """Stream the frames of a LAMMPS text dump (``custom``, ``atom`` or ``local``; ``.gz`` too).

    Parameters
    ----------
    path : path
    sort : bool
        Sort atom rows by ``id`` (LAMMPS writes them in processor order).

    Yields
    ------
    DumpFrame
    """
    with _open_text(path) as fh:
        while True:
            line = fh.readline()
            if not line:
                return
            if not line.startswith("ITEM: TIMESTEP"):
                if line.strip():
                    raise ValueError(f"{path}: expected 'ITEM: TIMESTEP', got {line.strip()!r}")
                continue
            step = int(fh.readline().split()[0])
            head = fh.readline()
            # Optional 'ITEM: TIME' / 'ITEM: UNITS' lines (dump_modify time/units yes).
            while head.startswith("ITEM: UNITS") or head.startswith("ITEM: TIME"):
                fh.readline()
                head = fh.readline()
            if head.startswith("ITEM: NUMBER OF ATOMS"):
                kind = "atoms"
            elif head.startswith("ITEM: NUMBER OF ENTRIES"):
                kind = "entries"
            else:
                raise ValueError(f"{path}: unexpected dump header {head.strip()!r}")
            n = int(fh.readline().split()[0])
            bb = fh.readline()
            if not bb.startswith("ITEM: BOX BOUNDS"):
                raise ValueError(f"{path}: expected BOX BOUNDS, got {bb.strip()!r}")
            flags = bb.split()[3:]
            tilt = "xy" in flags
            boundary = " ".join(f for f in flags if f not in ("xy", "xz", "yz", "abc", "origin"))
            box = np.array([[float(v) for v in fh.readline().split()] for _ in range(3)])
            colline = fh.readline()
            if kind == "atoms" and not colline.startswith("ITEM: ATOMS"):
                raise ValueError(f"{path}: expected 'ITEM: ATOMS', got {colline.strip()!r}")
            if kind == "entries" and not colline.startswith("ITEM: ENTRIES"):
                raise ValueError(f"{path}: expected 'ITEM: ENTRIES', got {colline.strip()!r}")
            cols = colline.split()[2:]
            data = _read_block(fh, n, len(cols))
            if sort and kind == "atoms" and "id" in cols and n > 1:
                data = data[np.argsort(data[:, cols.index("id")], kind="stable")]
            if not tilt and box.shape[1] > 2:
                box = box[:, :2]
            yield DumpFrame(step, kind, box, boundary, cols, data)


def read_dump(path: os.PathLike | str, sort: bool = True) -> List[DumpFrame]:
    """All frames of a dump as a list (use :func:`iter_dump` for large files)."""
    return list(iter_dump(path, sort=sort))


# ----------------------------------------------------------------------------- data files


def write_data(path: os.PathLike | str, x: np.ndarray, radii: np.ndarray, density=1.0,
               box: Optional[np.ndarray] = None, pad: Optional[float] = None,
               title: str = "USER-RUBBLE body") -> None:
    """Write a LAMMPS data file for ``atom_style sphere`` (one atom type): the one data-file
    writer of the package.

    Parameters
    ----------
    x : ndarray, shape (N, 3)
        Centres.
    radii : ndarray, shape (N,)
    density : float or ndarray
        Particle density (one value or one per particle).
    box : (3, 2) array_like, optional
        ``[[xlo, xhi], [ylo, yhi], [zlo, zhi]]``; default the centres' bounding box widened by
        ``pad`` (default ``2 r_max``).
    """
    x = np.asarray(x, dtype=float)
    r = np.asarray(radii, dtype=float)
    rho = np.broadcast_to(np.asarray(density, dtype=float), r.shape)
    if box is None:
        pad = 2.0 * r.max() if pad is None else pad
        box = np.column_stack([x.min(axis=0) - pad, x.max(axis=0) + pad])
    box = np.asarray(box, dtype=float)
    lines = [title, "", f"{len(r)} atoms", "1 atom types", ""]
    for d, ax in enumerate("xyz"):
        lines.append(f"{box[d, 0]:.17g} {box[d, 1]:.17g} {ax}lo {ax}hi")
    lines += ["", "Atoms # sphere", ""]
    for i in range(len(r)):
        lines.append(f"{i + 1} 1 {2 * r[i]:.17g} {rho[i]:.17g} "
                     f"{x[i, 0]:.17g} {x[i, 1]:.17g} {x[i, 2]:.17g}")
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def read_data(path: os.PathLike | str) -> dict:
    """Read ids, radii, densities and positions from an ``atom_style sphere`` data file."""
    rows = []
    with open(path) as fh:
        lines = fh.read().splitlines()
    k = next(i for i, s in enumerate(lines) if s.strip().startswith("Atoms"))
    for s in lines[k + 1:]:
        s = s.split("#")[0].strip()
        if not s:
            if rows:
                break
            continue
        if s[0].isalpha():
            break
        rows.append([float(v) for v in s.split()[:7]])
    a = np.array(rows)
    order = np.argsort(a[:, 0])
    a = a[order]
    return dict(id=a[:, 0].astype(int), radius=a[:, 2] / 2, density=a[:, 3], x=a[:, 4:7])
