"""USER-RUBBLE Python toolkit.

Start LAMMPS with the plugin loaded (:mod:`rubble.runtime`), read its output (:mod:`rubble.io`),
and analyse spin-up and triaxial runs.
"""

from .runtime import find_plugin, lammps_instance, lmp_command, run_deck
from .io import read_thermo_yaml, iter_dump, read_dump

__all__ = [
    "find_plugin",
    "lammps_instance",
    "lmp_command",
    "run_deck",
    "read_thermo_yaml",
    "iter_dump",
    "read_dump",
]
__version__ = "0.1.0"
