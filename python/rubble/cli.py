"""The ``rubble`` command: one entry point, with subcommands.

Example::

    rubble info
    rubble run inputs/spinup/in.spinup -v preset test -np 2
    rubble demo
"""

from __future__ import annotations

import argparse
import sys
from typing import List, Optional

EXAMPLES = """examples:
  rubble info                                  show the plugin, LAMMPS and MPI in use
  rubble run deck.in -v mu_S 0.5 -v beta 0.5   run a deck with the plugin loaded
  rubble run deck.in -np 2                     the same on 2 MPI ranks
  rubble demo                                  the small default scene, with its result
"""


DRIVER_MODULES = ("rubble.drivers.spinup", "rubble.drivers.triaxial", "rubble.drivers.sweep")


class UserError(Exception):
    """A mistake on the command line or in an input; reported as 'Error: ...', exit 1."""


def _cmd_info(args) -> int:
    from . import runtime

    print(f"rubble (python) : {__import__('rubble').__version__}")
    print(f"lammps wheel    : {runtime.lammps_version()}")
    print(f"plugin          : {runtime.find_plugin()}")
    print(f"MPI library     : {runtime.mpi_library()}")
    print(f"lmp command     : {' '.join(runtime.lmp_command(1))}")
    return 0


def _parse_vars(pairs: Optional[List[List[str]]]) -> dict:
    out = {}
    for name, value in pairs or []:
        out[name] = value
    return out


def _cmd_run(args) -> int:
    from . import runtime

    try:
        runtime.run_deck(args.deck, _parse_vars(args.var), nprocs=args.np, screen=True,
                         cwd=args.cwd, log=args.log)
    except runtime.LammpsError as e:
        raise UserError(e.message) from e
    return 0


def _cmd_demo(args) -> int:
    from . import demo

    return demo.main(outdir=args.outdir, nprocs=args.np)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rubble",
        description="USER-RUBBLE: SSDEM of rubble-pile asteroids in LAMMPS.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks instead of 'Error: ...'")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser("info", help="show the plugin, LAMMPS and MPI in use")
    s.set_defaults(func=_cmd_info)

    s = sub.add_parser("run", help="run a LAMMPS deck with the plugin loaded",
                       epilog="example: rubble run inputs/spinup/in.spinup -v preset test -np 2")
    s.add_argument("deck")
    s.add_argument("-v", "--var", nargs=2, action="append", metavar=("NAME", "VALUE"),
                   help="index variable for the deck (repeatable)")
    s.add_argument("-np", type=int, default=1, help="MPI ranks (default 1)")
    s.add_argument("--cwd", default=None, help="working directory (default: the deck's)")
    s.add_argument("--log", default="log.lammps", help="log file (default log.lammps)")
    s.set_defaults(func=_cmd_run)

    s = sub.add_parser("demo", help="run the small default scene and show its result",
                       epilog="example: rubble demo --outdir demo-output")
    s.add_argument("--outdir", default="demo-output", help="where outputs go")
    s.add_argument("-np", type=int, default=1, help="MPI ranks (default 1)")
    s.set_defaults(func=_cmd_demo)

    # Subcommands of the drivers (triaxial, spin-up, sweeps): each module has register(sub).
    import importlib

    for name in DRIVER_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name != name:
                raise
            continue
        mod.register(sub)
    return p


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except (UserError, FileNotFoundError, ValueError) as e:
        if args.debug:
            raise
        print(f"Error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
