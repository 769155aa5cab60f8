"""Classical joint-space time scalings (the course catalogue), all returning a PiecewisePolynomial.

- ``point_to_point`` (``single``): linear, cubic, quintic, trapezoidal (LSPB), bang-bang and S-curve
  from a start to a goal configuration, every joint synchronised to one duration; without a duration
  the minimum one under the velocity / acceleration / jerk limits, set by the slowest joint.
- ``via_points`` (``via``): several segments through via points: parabolic blends (Craig), clamped
  cubic spline, cubic with heuristic (or given) via velocities, quintic with given via velocities and
  accelerations.

- ``solve`` (``catalogue``): the whole solve of a ``ProfileProblem`` (which fields each profile
  accepts and which limits it can respect, the dense check, the refusals, the samples).

Units: rad (or m), s; arrays are (n_joints,) per configuration, (K, n_joints) for K waypoints.
"""

from .catalogue import APPLIES, JERK_LIMITED, METHODS, PROFILES, ProfileProblem, ProfileSolution, solve
from .common import JointParam, Profile
from .polynomial import JointPieces, PiecewisePolynomial, hermite, merge
from .single import POINT_TO_POINT, minimum_durations, point_to_point
from .via import VIA_METHODS, heuristic_velocities, via_points

__all__ = [
    "APPLIES",
    "JERK_LIMITED",
    "METHODS",
    "PROFILES",
    "ProfileProblem",
    "ProfileSolution",
    "solve",
    "JointParam",
    "JointPieces",
    "PiecewisePolynomial",
    "POINT_TO_POINT",
    "Profile",
    "VIA_METHODS",
    "heuristic_velocities",
    "hermite",
    "merge",
    "minimum_durations",
    "point_to_point",
    "via_points",
]
