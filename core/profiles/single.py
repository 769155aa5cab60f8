"""Point-to-point profiles: every joint from ``start`` to ``goal`` (n,) in one common duration T.

Per joint, with D = goal - start and d = |D| (rad, s):

- ``linear``: q = q0 + D t / T. Velocity D/T from t = 0 to T: the acceleration is impulsive at the
  ends. Minimum T = d / v_max.
- ``cubic``: the cubic with the given end positions and velocities (0 by default). At rest at both
  ends: q = q0 + D (3 s^2 - 2 s^3), s = t/T; peak speed 3d/(2T) at T/2, peak acceleration 6d/T^2 at
  the ends, so the minimum T = max(3d / (2 v_max), sqrt(6d / a_max)).
- ``quintic``: the quintic with the given end positions, velocities and accelerations (0 by
  default). At rest: q = q0 + D (10 s^3 - 15 s^4 + 6 s^5); peak speed 15d/(8T) at T/2; the
  acceleration 60 D s (1-s) (1-2s) / T^2 peaks where 6 s^2 - 6 s + 1 = 0, s = (3 - sqrt 3)/6, at
  10 d / (sqrt(3) T^2). Minimum T = max(15d / (8 v_max), sqrt(10 d / (sqrt(3) a_max))).
  With a jerk limit (beyond the course table): the quintic's jerk 60 - 360 s + 360 s^2 (times D/T^3)
  peaks at 60 D / T^3 at the ends, so T >= (60 d / j_max)^(1/3).
- ``bang-bang``: constant acceleration 4D/T^2 up to T/2, then -4D/T^2; peak speed 2d/T. Minimum
  T = max(2d / v_max, 2 sqrt(d / a_max)).
- ``trapezoidal`` (LSPB): blends of constant acceleration a over t_b at both ends, cruise at
  v = a t_b between: d = a t_b (T - t_b). Given a: t_b = T/2 - sqrt(T^2/4 - d/a), real only for
  a >= 4d/T^2 (equality: triangular, t_b = T/2). Given v: t_b = T - d/v, which needs
  d/T < v <= 2d/T. Minimum T: d/v + v/a when d >= v^2/a (the cruise velocity is reached),
  otherwise 2 sqrt(d/a) (triangular).
- ``s-curve``: the seven-phase jerk-limited profile: jerk +J, 0, -J (acceleration up to the peak
  a_p and back), cruise at v_p, then the mirror image. Reaching v_p from rest takes
  T_a = 2 sqrt(v_p/J) when v_p <= a_max^2/J (a_p = sqrt(v_p J) < a_max, no constant-acceleration
  phase), else T_a = v_p/a_max + a_max/J; the distance is d = v_p (T - T_a). Minimum T: d/v + T_a(v)
  when d >= v T_a(v) (there is a cruise), otherwise 2 T_a(v_p) with v_p T_a(v_p) = d:
  v_p = (d sqrt(J) / 2)^(2/3), or v_p = (-a^2/J + sqrt(a^4/J^2 + 4 a d)) / 2 when that v_p exceeds
  a^2/J. Given T (>= the minimum), d = v_p (T - T_a(v_p)) is increasing in v_p over the profiles
  without negative cruise, so v_p, hence the whole profile, is unique.

Synchronisation: without a duration every joint's own minimum is computed and the slowest sets T.
The other joints keep the same profile family and arrive at T: linear, cubic, quintic and
bang-bang are fixed by T; a trapezoidal joint cruises at min(v_max, 2d/T) (the smallest blend
acceleration its velocity limit allows; triangular when 2d/T is the smaller); an S-curve joint
keeps its jerk J and acceleration cap and its peak speed follows from T. Joints with D = 0 stay
still.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq

from ..errors import Infeasible, InvalidInput
from ..limits import Limits
from .common import JointParam, Profile, uniform
from .polynomial import JointPieces, hermite, merge

POINT_TO_POINT = ("linear", "cubic", "quintic", "trapezoidal", "bang-bang", "s-curve")
SQRT3 = math.sqrt(3.0)
_REL = 1e-12  # relative slack on admissible ranges, for values computed from the range's own formula

_NEEDS = {  # profile -> limits that can bound its minimum duration (any one suffices, * = required)
    "linear": ("velocity*",),
    "cubic": ("velocity", "acceleration"),
    "quintic": ("velocity", "acceleration", "jerk"),
    "bang-bang": ("velocity", "acceleration"),
    "trapezoidal": ("acceleration*", "velocity"),
    "s-curve": ("jerk*", "acceleration", "velocity"),
}


def _require(profile: str, limits: Limits) -> None:
    needs = _NEEDS[profile]
    required = [q.rstrip("*") for q in needs if q.endswith("*")]
    missing = [q for q in required if getattr(limits, q) is None]
    if not required and all(getattr(limits, q) is None for q in needs):
        missing = list(needs)
    if missing:
        which = " and ".join(f"limits.{q}" for q in missing) if required else " or ".join(f"limits.{q}" for q in needs)
        raise InvalidInput(
            f"without a duration the {profile} profile takes the minimum duration under {which}: give "
            f"{which}, or give a duration",
            field=("limits",),
            profile=profile,
        )


def _scurve_accel_time(v: float, jerk: float, accel: float | None) -> float:
    """Time T_a to reach speed v from rest with jerk J and acceleration cap a (s)."""
    if accel is None or v * jerk <= accel * accel:
        return 2.0 * math.sqrt(v / jerk)
    return v / accel + accel / jerk


def scurve_minimum(d: float, jerk: float, accel: float | None = None, speed: float | None = None) -> float:
    """Minimum duration (s) of a rest-to-rest S-curve over distance d; see the module docstring."""
    if d == 0:
        return 0.0
    if speed is not None:
        ta = _scurve_accel_time(speed, jerk, accel)
        if d >= speed * ta:
            return d / speed + ta
    vp = (d * math.sqrt(jerk) / 2.0) ** (2.0 / 3.0)
    if accel is not None and vp * jerk > accel * accel:
        q = accel * accel / jerk
        vp = 2.0 * accel * d / (q + math.sqrt(q * q + 4.0 * accel * d))  # stable form of the root
    return 2.0 * _scurve_accel_time(vp, jerk, accel)


def scurve_peak_velocity(d: float, duration: float, jerk: float, accel: float | None) -> float:
    """The peak speed v_p of the S-curve covering d in exactly ``duration`` (>= its minimum)."""
    top = jerk * duration**2 / 16.0  # no cruise, no constant-acceleration phase
    if accel is not None and top * jerk > accel * accel:
        top = accel * (duration / 2.0 - accel / jerk)

    def excess(v: float) -> float:
        return v * (duration - _scurve_accel_time(v, jerk, accel)) - d

    if excess(top) <= 0:  # at the minimum duration itself (rounding)
        return top
    # v_p >= d / T (excess <= 0 there); the tolerance is on v_p itself, not on the bracket, which
    # is J T^2 / 16 wide and for a large jerk stopped the search at v_p ~ 0 (the goal missed)
    return brentq(excess, d / duration, top, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=200)


def minimum_durations(profile: str, distance: np.ndarray, limits: Limits) -> np.ndarray:
    """Each joint's own minimum duration (n,) in s for |D| = ``distance`` (n,) under ``limits``."""
    _require(profile, limits)
    d = np.abs(np.asarray(distance, float))
    v, a, j = limits.velocity, limits.acceleration, limits.jerk
    terms = []
    if profile == "linear":
        terms.append(d / v)
    elif profile in ("cubic", "quintic", "bang-bang"):
        kv, ka = {"cubic": (1.5, 6.0), "quintic": (15.0 / 8.0, 10.0 / SQRT3), "bang-bang": (2.0, 4.0)}[profile]
        if v is not None:
            terms.append(kv * d / v)
        if a is not None:
            terms.append(np.sqrt(ka * d / a))
        if j is not None and profile == "quintic":  # its jerk peaks at 60 D / T^3 at the ends
            terms.append(np.cbrt(60.0 * d / j))
    elif profile == "trapezoidal":
        tri = 2.0 * np.sqrt(d / a)
        if v is None:
            terms.append(tri)
        else:
            terms.append(np.where(d >= v**2 / a, d / v + v / a, tri))
    elif profile == "s-curve":
        terms.append(
            np.array([
                scurve_minimum(float(d[k]), float(j[k]), None if a is None else float(a[k]),
                               None if v is None else float(v[k]))
                for k in range(d.size)
            ])
        )
    return np.max(terms, axis=0)


def _still(q0: float, duration: float) -> JointPieces:
    return JointPieces(np.array([0.0, duration]), np.array([[q0]]))


def _trapezoid(q0: float, D: float, duration: float, tb: float) -> JointPieces:
    """Blends of t_b at both ends; the acceleration follows from d = a t_b (T - t_b) exactly."""
    a = D / (tb * (duration - tb))
    v = a * tb
    return JointPieces.from_lists(
        [0.0, tb, duration - tb],
        [[q0, 0.0, a / 2], [q0 + a * tb**2 / 2, v, 0.0], [q0 + D - a * tb**2 / 2, v, -a / 2]],
        duration,
    )


class ScurvePhases(NamedTuple):
    """The seven phases of a rest-to-rest S-curve over a distance d >= 0 (see the module docstring):
    their ``durations`` and constant ``jerks`` (7,) each, and its peak speed and acceleration."""

    durations: list[float]
    jerks: list[float]
    peak_velocity: float
    peak_acceleration: float


def scurve_phases(d: float, duration: float, jerk: float, accel: float | None) -> ScurvePhases:
    """The S-curve over distance d >= 0 in exactly ``duration`` (>= ``scurve_minimum``) with jerk J
    and acceleration cap ``accel``: phases of jerk +J, 0, -J, 0 (cruise), -J, 0, +J; a phase a
    profile does not need (no constant acceleration, no cruise) lasts 0."""
    vp = scurve_peak_velocity(d, duration, jerk, accel)
    ta = _scurve_accel_time(vp, jerk, accel)
    ap = math.sqrt(vp * jerk) if accel is None or vp * jerk <= accel * accel else accel
    tj = ap / jerk
    tac = max(ta - 2.0 * tj, 0.0)
    tv = max(duration - 2.0 * ta, 0.0)
    return ScurvePhases([tj, tac, tj, tv, tj, tac, tj], [jerk * s for s in (1, 0, -1, 0, -1, 0, 1)], vp, ap)


def _scurve(q0: float, D: float, duration: float, jerk: float, accel: float | None) -> tuple[JointPieces, dict]:
    sign = math.copysign(1.0, D)
    profile = scurve_phases(abs(D), duration, jerk, accel)
    phases, vp, ap = profile.durations, profile.peak_velocity, profile.peak_acceleration
    jerks = [sign * j for j in profile.jerks]
    starts, coeffs = [], []
    t, q, qd, qdd = 0.0, q0, 0.0, 0.0
    for h, jk in zip(phases, jerks, strict=True):
        starts.append(t)
        coeffs.append([q, qd, qdd / 2, jk / 6])
        q, qd, qdd = q + qd * h + qdd * h**2 / 2 + jk * h**3 / 6, qd + qdd * h + jk * h**2 / 2, qdd + jk * h
        t += h
    info = {"phase_durations": phases, "peak_velocity": sign * vp, "peak_acceleration": sign * ap, "jerk": sign * jerk}
    return JointPieces.from_lists(starts, coeffs, duration), info


def point_to_point(
    profile: str,
    start: np.ndarray,
    goal: np.ndarray,
    limits: Limits,
    names,
    duration: float | None = None,
    *,
    start_velocity: np.ndarray | None = None,
    goal_velocity: np.ndarray | None = None,
    start_acceleration: np.ndarray | None = None,
    goal_acceleration: np.ndarray | None = None,
    blend_acceleration: JointParam | None = None,
    cruise_velocity: JointParam | None = None,
) -> Profile:
    """The ``profile`` from ``start`` to ``goal`` (n,) rad; see the module docstring.

    ``duration`` None: the minimum duration under ``limits`` (slowest joint). End velocities (n,)
    apply to cubic and quintic, end accelerations (n,) to quintic; ``blend_acceleration`` or
    ``cruise_velocity`` (rad/s^2, rad/s, magnitudes) to trapezoidal with a duration.
    Raises InvalidInput for a missing limit, Infeasible for a duration or a trapezoid parameter
    outside its admissible range (the range is in the message and ``details``).
    """
    if profile not in POINT_TO_POINT:
        raise InvalidInput(f"unknown profile '{profile}'; use one of {list(POINT_TO_POINT)}", field=("profile",))
    q0, qf = np.asarray(start, float), np.asarray(goal, float)
    n = q0.size
    D = qf - q0
    d = np.abs(D)
    zeros = np.zeros(n)
    v0 = zeros if start_velocity is None else np.asarray(start_velocity, float)
    vf = zeros if goal_velocity is None else np.asarray(goal_velocity, float)
    a0 = zeros if start_acceleration is None else np.asarray(start_acceleration, float)
    af = zeros if goal_acceleration is None else np.asarray(goal_acceleration, float)
    rest = not (v0.any() or vf.any() or a0.any() or af.any())
    notes: list[str] = []
    extra: dict = {}

    minimum = None
    if duration is None:
        if not rest:
            raise InvalidInput(
                "the minimum duration is computed for motions that start and end at rest; "
                "give a duration for non-zero end velocities or accelerations",
                field=("duration",),
            )
        if not d.any():
            raise InvalidInput(
                "start equals goal for every joint: there is no minimum duration; give a duration to hold still",
                field=("goal",),
            )
        minimum = minimum_durations(profile, d, limits)
        duration = float(minimum.max())
        k = int(np.argmax(minimum))
        extra["minimum"] = {"duration": duration, "joint_durations": minimum, "limiting_joint": names[k]}
        notes.append(
            f"duration {duration:.6g} s is the minimum of the {profile} profile under the limits, set by "
            f"{names[k]}" + ("; the other joints are slowed to arrive together" if n > 1 else "")
        )
    T = float(duration)
    segment: dict = {"start": 0.0, "end": T}
    pieces: list[JointPieces] = []
    degree = {"linear": 1, "cubic": 3, "quintic": 5, "trapezoidal": 2, "bang-bang": 2, "s-curve": 3}[profile]

    if profile == "linear":
        pieces = [JointPieces(np.array([0.0, T]), np.array([[q0[j], D[j] / T]])) for j in range(n)]
        segment["velocity"] = D / T
        notes.append("linear profile: the velocity steps from 0 to D/T at t = 0 and back to 0 at t = T, so the "
                     "acceleration is impulsive at both ends (the samples show 0 inside)")
    elif profile in ("cubic", "quintic"):
        left = np.stack([q0, v0] + ([a0] if profile == "quintic" else []), axis=-1)[None]
        right = np.stack([qf, vf] + ([af] if profile == "quintic" else []), axis=-1)[None]
        c = hermite(np.array([T]), left, right)[0]
        pieces = [JointPieces(np.array([0.0, T]), c[j][None]) for j in range(n)]
        if profile == "cubic":
            notes.append("cubic profile: the acceleration steps from 0 (rest) to its start value at t = 0 and "
                         "back at t = T, so the jerk is impulsive at the ends")
    elif profile == "bang-bang":
        acc = 4.0 * D / T**2
        pieces = [
            JointPieces.from_lists(
                [0.0, T / 2], [[q0[j], 0.0, acc[j] / 2], [q0[j] + D[j] / 2, 2 * D[j] / T, -acc[j] / 2]], T
            )
            for j in range(n)
        ]
        segment.update({"switch_time": T / 2, "peak_velocity": 2 * D / T, "acceleration": acc})
    elif profile == "trapezoidal":
        tb = _trapezoid_blend_times(D, T, limits, names, minimum, blend_acceleration, cruise_velocity)
        pieces = [_still(q0[j], T) if D[j] == 0 else _trapezoid(q0[j], D[j], T, tb[j]) for j in range(n)]
        with np.errstate(divide="ignore", invalid="ignore"):
            acc = np.where(D == 0, 0.0, D / (tb * (T - tb)))
        segment.update({"blend_time": tb, "linear_time": T - 2 * tb, "cruise_velocity": acc * tb,
                        "blend_acceleration": acc})
    elif profile == "s-curve":
        if limits.jerk is None:
            raise InvalidInput("the s-curve profile takes its jerk from limits.jerk: give limits.jerk",
                               field=("limits", "jerk"))
        if minimum is None:
            own = minimum_durations(profile, d, limits)
            k = int(np.argmax(own))
            if T < own[k] * (1 - _REL):
                raise Infeasible(
                    f"duration {T:g} s is below the minimum {own[k]:.6g} s of the s-curve profile of {names[k]} "
                    f"under its jerk / acceleration / velocity limits; admissible durations are >= {own[k]:.6g} s",
                    field=("duration",), joint=names[k], minimum=float(own[k]), value=T,
                )
        infos = []
        for j in range(n):
            if D[j] == 0:
                pieces.append(_still(q0[j], T))
                infos.append({"phase_durations": [0.0] * 7, "peak_velocity": 0.0, "peak_acceleration": 0.0,
                              "jerk": 0.0})
                continue
            accel = None if limits.acceleration is None else float(limits.acceleration[j])
            p, info = _scurve(q0[j], D[j], T, float(limits.jerk[j]), accel)
            pieces.append(p)
            infos.append(info)
        segment.update({key: [info[key] for info in infos] for key in infos[0]})
    if profile in ("trapezoidal", "bang-bang"):
        notes.append(f"{profile} profile: the acceleration steps at the phase boundaries, so the jerk is "
                     "impulsive there (the samples show 0 inside the phases)")
    return Profile(merge(pieces, degree), [segment], notes, extra)


def _trapezoid_blend_times(
    D: np.ndarray, T: float, limits: Limits, names, minimum: np.ndarray | None,
    blend_acceleration: JointParam | None, cruise_velocity: JointParam | None,
) -> np.ndarray:
    """Blend time t_b (n,) of every joint (0 where D = 0); see the module docstring."""
    d = np.abs(D)
    tb = np.zeros(d.size)
    if minimum is not None:  # synchronised minimum time: cruise at min(v_max, 2d/T)
        vmax = limits.velocity if limits.velocity is not None else np.full(d.size, np.inf)
        for j in np.flatnonzero(d):
            tb[j] = T / 2 if 2 * d[j] / T <= vmax[j] else T - d[j] / vmax[j]
        return tb
    if blend_acceleration is None and cruise_velocity is None:
        if limits.acceleration is not None:
            blend_acceleration = JointParam.from_limit(limits.acceleration, ("limits", "acceleration"))
        elif limits.velocity is not None:  # a limit, not a set point: cruise at min(v_max, 2d/T)
            cruise_velocity = JointParam(np.minimum(limits.velocity, 2 * d / T), ("limits", "velocity"),
                                        per_joint=not uniform(limits.velocity))
        else:
            raise InvalidInput(
                "a trapezoidal profile with a duration needs blend_acceleration or cruise_velocity "
                "(or limits.acceleration / limits.velocity to take them from)",
                field=("blend_acceleration",),
            )
    for j in np.flatnonzero(d):
        if blend_acceleration is not None:
            a = float(blend_acceleration.values[j])
            amin = 4 * d[j] / T**2
            if a < amin * (1 - _REL):
                raise Infeasible(
                    f"blend acceleration {a:g} of {names[j]} is too small to cover |D| = {d[j]:.6g} in {T:g} s: "
                    f"admissible blend accelerations are >= 4|D|/T^2 = {amin:.6g} (equality: triangular velocity)",
                    field=blend_acceleration.at(j), joint=names[j], value=a, minimum=amin,
                )
            disc = max(T * T - 4 * d[j] / a, 0.0)
            tb[j] = min(2 * (d[j] / a) / (T + math.sqrt(disc)), T / 2)  # T/2 - sqrt(T^2/4 - d/a), stably
        else:
            v = float(cruise_velocity.values[j])
            lo, hi = d[j] / T, 2 * d[j] / T
            if not (lo < v <= hi * (1 + _REL)) or T - d[j] / v <= 0:
                raise Infeasible(
                    f"cruise velocity {v:g} of {names[j]} cannot cover |D| = {d[j]:.6g} in {T:g} s with parabolic "
                    f"blends: admissible cruise velocities are in (|D|/T, 2|D|/T] = ({lo:.6g}, {hi:.6g}]",
                    field=cruise_velocity.at(j), joint=names[j], value=v, minimum=lo, maximum=hi,
                )
            tb[j] = min(T - d[j] / v, T / 2)
    return tb
