"""Published triaxial calibration values to compare a sweep with.

Zhang, Michel, Richardson et al. (2018), ApJ 857:15, Table 1 gives, for each of its parameter
sets (interparticle friction mu_S, shape parameter beta, cohesion c), the friction angle phi of
the Drucker-Prager fit through three drained triaxial tests (sigma_3 = 50, 100, 200 kPa) with its
90% interval, the bulk cohesion C for the cohesive sets, Young's modulus E at each pressure and
Poisson's ratio nu at 100 kPa. Only the four sets quoted here are kept in the package (sets 1, 6
and 12 cohesionless, set 17 cohesive); a sweep's other sets have no published value to show.

The values are the study's, transcribed; nothing here is computed.
"""

from __future__ import annotations

from typing import NamedTuple, Optional, Tuple

__all__ = ["PublishedSet", "TABLE1", "PRESSURES", "lookup"]

PRESSURES = (50e3, 100e3, 200e3)  # confining pressures of Table 1's E values (Pa)


class PublishedSet(NamedTuple):
    mu_s: float
    beta: float
    c: float                                   # interparticle cohesion (Pa)
    phi: float                                 # friction angle (deg)
    phi_half: float                            # half-width of its 90% interval (deg)
    C: Optional[Tuple[float, float]]           # bulk cohesion and half-width (Pa); None if c = 0
    E: Tuple[float, float, float]              # Young's modulus at PRESSURES (Pa)
    nu: float                                  # Poisson's ratio at 100 kPa


TABLE1 = {
    1: PublishedSet(0.3, 0.3, 0.0, 30.3, 0.2, None, (76.8e6, 100.5e6, 124.6e6), 0.277),
    6: PublishedSet(0.5, 0.5, 0.0, 40.6, 0.5, None, (105.2e6, 121.9e6, 137.1e6), 0.237),
    12: PublishedSet(1.0, 1.0, 0.0, 56.3, 0.0, None, (124.8e6, 136.1e6, 146.9e6), 0.215),
    17: PublishedSet(0.5, 0.5, 313.8e3, 41.8, 1.3, (12.2e3, 8.6e3),
                     (123.9e6, 132.4e6, 139.4e6), 0.219),
}


def lookup(mu_s: float, beta: float, c: float, rel: float = 1e-6) -> Optional[Tuple[int, PublishedSet]]:
    """Table 1's set number and values for (mu_S, beta, c), or None if it does not publish them.

    c is compared relative to the larger of the two values (a grid may write 313800 or 3.138e5),
    mu_S and beta to ``rel`` absolutely."""
    for k, s in TABLE1.items():
        if (abs(s.mu_s - mu_s) <= rel and abs(s.beta - beta) <= rel
                and abs(s.c - c) <= rel * max(abs(s.c), abs(c), 1.0)):
            return k, s
    return None
