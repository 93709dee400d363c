"""Find the plugin, MPI and LAMMPS, and start LAMMPS with USER-RUBBLE loaded.

Nothing here needs the user to set library paths: MPI is resolved from the ``mpich`` wheel (or
the copy that an older ``lammps`` wheel carries) and the plugin from ``build/rubbleplugin.so`` of
this repository (``build-<lammps version>/`` for another release, or ``$RUBBLE_PLUGIN``).
"""

from __future__ import annotations

import ctypes
import os
import shlex
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Mapping, Optional, Sequence

PLUGIN_NAME = "rubbleplugin.so"


def repo_root() -> Path:
    """Top directory of the USER-RUBBLE checkout this package was installed from."""
    return Path(__file__).resolve().parents[2]


def deck_path(study: str, name: str) -> Path:
    """The input deck ``inputs/<study>/<name>`` of this checkout (the one deck locator)."""
    return repo_root() / "inputs" / study / name


def build_dir() -> Path:
    """Build folder of the plugin for the ``lammps`` wheel of this environment.

    ``make LAMMPS=<version>`` builds against another release into ``build-<version>/`` (and its
    own ``.venv-<version>``); the default release builds into ``build/``. A plugin loads only
    into the release it was built for, so each environment looks for its own build first.
    """
    try:
        own = repo_root() / f"build-{lammps_version()}"
    except metadata.PackageNotFoundError:
        own = None
    if own is not None and (own / PLUGIN_NAME).is_file():
        return own
    return repo_root() / "build"


def find_plugin() -> Path:
    """Path of ``rubbleplugin.so``.

    Looks at ``$RUBBLE_PLUGIN`` (a file), then the checkout's build folder for this
    environment's LAMMPS (:func:`build_dir`).

    Raises
    ------
    FileNotFoundError
        If the plugin has not been built; the message says how to build it.
    """
    env = os.environ.get("RUBBLE_PLUGIN")
    if env:
        p = Path(env)
        if not p.is_file():
            raise FileNotFoundError(f"RUBBLE_PLUGIN={env} is not a file")
        return p.resolve()
    p = build_dir() / PLUGIN_NAME
    if not p.is_file():
        raise FileNotFoundError(f"{p} not found: run `make` in {repo_root()} to build the plugin")
    return p


def plugin_dir() -> str:
    """Directory of the plugin, for the ``lammps.plugins`` entry point ('' if not built)."""
    try:
        return str(find_plugin().parent)
    except FileNotFoundError:
        return ""


def mpi_library() -> Optional[Path]:
    """``libmpi.so.12`` of the ``mpich`` wheel, or None when that wheel is absent."""
    try:
        files = metadata.files("mpich") or []
    except metadata.PackageNotFoundError:
        return None
    for f in files:
        if f.name == "libmpi.so.12":
            return Path(f.locate()).resolve()
    return None


def bundled_mpi() -> Optional[Path]:
    """The MPICH that the ``lammps`` wheel carries in ``lammps.libs``, or None.

    The 2023 and 2024 wheels load their own renamed copy through liblammps' RPATH (and the
    plugin links that copy, see CMakeLists.txt); the 2025 wheel needs the ``mpich`` wheel's.
    """
    try:
        libs = lammps_package_dir().parent / "lammps.libs"
    except ImportError:
        return None
    found = sorted(p for pat in ("libmpi-*.so*", "libmpich-*.so*") for p in libs.glob(pat))
    return found[0] if found else None


def lammps_package_dir() -> Path:
    import importlib.util

    spec = importlib.util.find_spec("lammps")
    if spec is None or spec.origin is None:
        raise ImportError("the `lammps` Python package is not installed: run `make venv`")
    return Path(spec.origin).parent


def _preload_mpi() -> None:
    # liblammps of the default wheel needs libmpi.so.12 by name, which no library path of this
    # process points at; a wheel with its own MPI must not get a second one beside it
    if bundled_mpi() is not None:
        return
    lib = mpi_library()
    if lib is not None:
        ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)


def lmp_environment(base: Optional[Mapping[str, str]] = None) -> dict:
    """Environment in which the LAMMPS executable finds MPI and auto-loads the plugin."""
    env = dict(os.environ if base is None else base)
    lib = mpi_library()
    if lib is not None:
        env["LD_LIBRARY_PATH"] = os.pathsep.join(
            p for p in (str(lib.parent), env.get("LD_LIBRARY_PATH", "")) if p
        )
    if "RUBBLE_LMP" in env and "LAMMPS_PLUGIN_PATH" in env and "RUBBLE_PLUGIN" not in env:
        return env  # a site LAMMPS with its own plugin path
    env["LAMMPS_PLUGIN_PATH"] = str(find_plugin().parent)
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def lmp_command(nprocs: int = 1) -> list:
    """Command line that starts the LAMMPS executable on ``nprocs`` MPI ranks.

    On a cluster, ``$RUBBLE_LMP`` names the site LAMMPS executable and ``$RUBBLE_MPIRUN`` its
    launcher (e.g. ``srun`` or ``mpirun -np {n}``; ``{n}`` is replaced by the rank count).
    """
    site_lmp = os.environ.get("RUBBLE_LMP")
    site_run = os.environ.get("RUBBLE_MPIRUN")
    if site_lmp or site_run:
        launcher = shlex.split(site_run.replace("{n}", str(nprocs))) if site_run else []
        return launcher + [site_lmp or "lmp"]
    exe = lammps_package_dir() / "lmp"
    if not exe.is_file():
        found = shutil.which("lmp")
        if not found:
            raise FileNotFoundError("no LAMMPS executable found (lammps wheel missing?)")
        exe = Path(found)
    if nprocs <= 1:
        return [str(exe)]
    mpirun = Path(sys.executable).parent / "mpirun"
    if not mpirun.exists():
        found = shutil.which("mpirun")
        if not found:
            raise FileNotFoundError("no mpirun found: install the mpich wheel (make venv)")
        mpirun = Path(found)
    cmd = [str(mpirun), "-np", str(nprocs)]
    if nprocs > (os.cpu_count() or 1) and "MPIR_CVAR_CH4_PROGRESS_THROTTLE" not in os.environ:
        # more ranks than cores (a test of many ranks on a laptop): a rank that waits for a
        # message yields its core after a few empty polls instead of spinning, so the rank it
        # waits for can run (MPICH ch4; measured on a 2-core machine with two other jobs: 3 ranks
        # of the tiny spin-up body 257 s -> 148 s for 2,000 steps; docs/accuracy.md)
        cmd += ["-genv", "MPIR_CVAR_CH4_PROGRESS_THROTTLE", "1"]
    return cmd + [str(exe)]


class LammpsError(RuntimeError):
    """A LAMMPS run stopped with an error; ``.message`` holds LAMMPS' ERROR line."""

    def __init__(self, message: str, output: str = ""):
        super().__init__(message)
        self.message = message
        self.output = output


def _error_line(text: str) -> str:
    for line in text.splitlines():
        if "ERROR" in line:
            return line.strip()
    tail = text.strip().splitlines()[-5:]
    return " | ".join(tail) if tail else "LAMMPS failed without output"


def run_deck(
    deck: os.PathLike | str,
    variables: Optional[Mapping[str, object]] = None,
    nprocs: int = 1,
    cwd: Optional[os.PathLike | str] = None,
    log: Optional[str] = "log.lammps",
    screen: bool = False,
    timeout: Optional[float] = None,
    extra_args: Sequence[str] = (),
) -> subprocess.CompletedProcess:
    """Run a LAMMPS input deck with the plugin loaded.

    Parameters
    ----------
    deck : path
        Input file.
    variables : mapping, optional
        Index variables passed as ``-var name value``.
    nprocs : int
        MPI ranks.
    cwd : path, optional
        Working directory (defaults to the deck's directory).
    log : str or None
        Log file name (``None`` for no log).
    screen : bool
        Stream LAMMPS' screen output to this process' stdout instead of capturing it.

    Raises
    ------
    LammpsError
        When LAMMPS exits with an error; the message is LAMMPS' ERROR line.
    """
    deck = Path(deck).resolve()
    if not deck.is_file():
        raise FileNotFoundError(f"input deck {deck} not found")
    if int(nprocs) < 1:
        raise ValueError(f"MPI ranks must be >= 1, got {nprocs}")
    cmd = lmp_command(nprocs) + ["-in", str(deck), "-nocite"]
    cmd += ["-log", log if log else "none"]
    for k, v in (variables or {}).items():
        cmd += ["-var", str(k), str(v)]
    cmd += list(extra_args)
    kw = dict(cwd=str(cwd or deck.parent), env=lmp_environment(), timeout=timeout)
    if screen:
        # echo LAMMPS' screen output as it comes, and keep it for the error message
        lines = []
        with subprocess.Popen(cmd, text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              cwd=kw["cwd"], env=kw["env"]) as p:
            assert p.stdout is not None
            for line in p.stdout:
                sys.stdout.write(line)
                lines.append(line)
            p.wait(timeout=timeout)
        proc = subprocess.CompletedProcess(cmd, p.returncode, "".join(lines), "")
        out = proc.stdout
    else:
        proc = subprocess.run(cmd, text=True, capture_output=True, **kw)
        out = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise LammpsError(_error_line(out), out)
    proc.output = out  # type: ignore[attr-defined]
    return proc


def lammps_instance(args: Optional[Sequence[str]] = None, comm=None, load_plugin: bool = True):
    """A ``lammps.lammps`` instance with MPI resolved and the plugin loaded.

    Parameters
    ----------
    args : sequence of str, optional
        LAMMPS command-line arguments (default: no log file, no screen output).
    comm : mpi4py communicator, optional
    load_plugin : bool
        Issue ``plugin load`` for ``rubbleplugin.so``.
    """
    _preload_mpi()
    # The instance loads the plugin explicitly; an inherited auto-load path would load it twice.
    os.environ.pop("LAMMPS_PLUGIN_PATH", None)
    import lammps

    if args is None:
        args = ["-log", "none", "-screen", "none", "-nocite"]
    lmp = lammps.lammps(cmdargs=list(args), comm=comm)
    if load_plugin:
        lmp.command(f"plugin load {find_plugin()}")
    return lmp


def lammps_version() -> str:
    """Version string of the LAMMPS wheel, e.g. '2025.7.22.4.0'."""
    return metadata.version("lammps")

