"""A synthetic sweep runner for tests: a known Drucker-Prager material, no LAMMPS.

Each call appends a line to ``calls.log`` in the sweep directory, so a test can count how many
cases really ran; ``crash_on`` in the environment makes one case fail (an interrupted sweep).
"""

import math
import os

PHI_TRUE = 32.0
C_TRUE = 5000.0


def case(params, preset, workdir, nprocs):
    with open(os.path.join(os.path.dirname(os.path.dirname(workdir)), "calls.log"), "a") as fh:
        fh.write(f"{sorted(params.items())}\n")
    if os.environ.get("RUBBLE_TEST_CRASH_ON") == str(params["sigma3"]):
        raise RuntimeError("simulated crash")
    s3 = params["sigma3"]
    sin = math.sin(math.radians(PHI_TRUE + 10 * (params["mu_s"] - 0.5)))
    s = 2 * sin / (math.sqrt(3) * (3 - sin))
    # triaxial failure: s1 > s2 = s3; sqrt(J2) = (s1 - s3)/sqrt(3), I1 = s1 + 2 s3
    c = C_TRUE * (params["c"] > 0)
    s1 = (c + 2 * s * s3 + s3 / math.sqrt(3)) / (1 / math.sqrt(3) - s)
    return dict(E=1e7 * (1 + params["beta"]), nu=0.25, sigma1_peak=s1, sigma3=s3,
                I1=s1 + 2 * s3, sqrtJ2=(s1 - s3) / math.sqrt(3))
