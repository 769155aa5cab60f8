"""Alternative objectives along a JointPath with CasADi / IPOPT: least jerk, least energy, and the
minimum time under jerk limits.

Objectives (``optimise(path, limits, robot, objective, ...)``):

- ``jerk``:   least integrated weighted squared joint jerk  int sum_j w_j qddd_j^2 dt  in a total time T;
- ``energy``: least integrated weighted squared joint torque int sum_j w_j tau_j^2 dt in T (the
              copper-loss model; needs a robot model);
- ``time``:   the least T under velocity, acceleration, torque and jerk limits (``limits.jerk``).

T is ``duration`` if given, else ``time_factor`` (default 1.5) x the TOPP-RA minimum time T_min
(``core.topp.time_optimal``, which ignores jerk and so is a lower bound on every duration here).
A T below T_min is ``Infeasible``.

Formulation: time domain, multiple shooting. With r the chord length along the path (the unit
``core.topp`` solves in: |dq/dr| ~ 1), N stages (variables: their durations; their sum is T for
``jerk`` and ``energy``, minimised for ``time``), states (r, v = dr/dt, a = d2r/dt2) at the N+1
nodes and a constant path jerk j = d3r/dt3 on each stage, so r(t) is a cubic polynomial in t on
every stage and the stage map is exact: r' = r + v h + a h^2/2 + j h^3/6, v' = v + a h + j h^2/2,
a' = a + j h.

Segments: the stages are grouped into segments whose end nodes are pinned to knots of the path
and whose stages are of equal duration. A path piece that lasts at least ``MIN_PER_SEGMENT`` stages
(of TOPP-RA's time rescaled to T, at N stages in T) is a segment of its own; consecutive shorter
pieces are grouped into one segment until it lasts that long (``segments.group_pieces``). A
blended path's blends shorter than that are not grouped: each is a segment of its own
(``BLEND_STAGES`` stages at least), and every other piece shorter than ``MIN_PER_SEGMENT`` stages
gets 1 at least (``segments.Segments.create``). N_g stages per segment, in proportion to its time:
the stage count stays about N however many pieces the path has (a task-space path has one per IK
point), but for the stages a blended path's short blends take.
Collocation points: K per stage, equally spaced from its start to its end (K = 3; for the jerk
objective or ``limits.jerk`` on grouped segments up to ``MAX_POINTS``, so that each piece has about
``POINTS_PER_PIECE`` of them: q''' steps at every knot of a cubic path; ``BLEND_POINTS`` on a
layout with short blends of their own). Every point is assigned a
path piece of its segment (first from the warm start); its q'(r), q''(r), q'''(r) are that
piece's exact polynomial (Taylor coefficients about its middle, from ``JointPath.bspline``) at the
state-dependent r, exact and differentiable (IPOPT gets exact Hessians). Where a solution moves a
point beyond its piece by more than ``ASSIGN_TOLERANCE`` of the piece's length, the point is
re-assigned and the problem re-solved (at most ``MAX_REASSIGN`` times per round); a segment of one
piece never needs that. The path-projected dynamics m(r), c(r), g(r) (tau = m a + c v^2 + g,
``RobotModel.path_dynamics``, Pinocchio, which has no CasADi bindings in the pip ``pin``) are
fitted per piece by a polynomial of degree ``DYNAMICS_DEGREE`` at Chebyshev points; so are, with
a frame speed limit (``limits.cartesian``, core.cartesian.FrameSpeedLimit), the squared frame
speeds per unit of r-speed |J_v(q) q'(r)|^2 and |J_w(q) q'(r)|^2, which make the frame speeds an
upper bound on v that depends on r only.
Joint quantities by the chain rule:
    qd = q' v,  qdd = q'' v^2 + q' a,  qddd = q''' v^3 + 3 q'' v a + q' j.
Constraints: every limit (joint velocity, acceleration, jerk, torque; frame speeds, as squared
ratios) at every collocation point, tightened to ``MARGINS`` of the limit (per stage);
v >= 0 at the nodes; r(0) = 0, r(T) = R; boundary path speeds; path acceleration 0 at rest ends
for ``jerk`` and ``time``, and for ``energy`` with ``limits.jerk`` (from rest, a jump of
acceleration is an infinite jerk).
Integrals by composite Simpson's rule on each stage. The solution is read as what it is, a
``JerkTimedTrajectory`` (s(t) cubic per stage). It is then checked densely by ``core.verify``;
where a limit is exceeded between the collocation points by more than its tolerance, the margins
of that quantity in the stages where it is exceeded are tightened by the excess (in all stages
when the last tightening did not reduce it) and the problem re-solved (at most ``MAX_ROUNDS``
rounds; ``MAX_ROUNDS_EXACT`` when every segment is one piece). If grouped segments give no
feasible trajectory, the problem is solved again with one segment per piece.

Warm start: the TOPP-RA solution rescaled uniformly in time to T (for ``time``: to 1.1 T_min);
re-solves start from the last solution and its multipliers (IPOPT warm start, ``WARM_OPTIONS``).
Scaling: IPOPT sees every variable in units of the motion (``layout.Units``: r in R, times in the
warm start's T and its stage duration), so a 1e-5 rad move is the same NLP as a 1 rad one; the
objective is scaled to 1 at a smooth motion through the warm start's nodes (``rounds.Attempt.reference``:
the quintic time scaling), not at the warm start, whose stages carry no jerk where TOPP-RA's speed
steps (velocity limits alone).
Derivatives for IPOPT are built per stage and scattered into place (see ``build.nlp``).

Solver control: IPOPT silent (print_level 0, sb yes, print_time off), at most ``MAX_ITER``
iterations, ``budget_s`` seconds of CPU time and ``build.WALL_SHARE`` of it in wall time; a return
status other than Solve_Succeeded / Solved_To_Acceptable_Level raises ``SolverFailed`` with
``details["status"]`` the IPOPT status. Before any solve the cost is predicted (``cost``): over
half of ``budget_s`` it is ``BudgetExceeded`` at gridpoints, naming the prediction and what fits.

Accuracy (``accuracy``): every answer is solved again on about half its stages; with the order 2
of the discretisation error (measured) and the margins' first-order cost (IPOPT's multipliers),
``OptimalResult.estimated_excess`` is the relative excess of the objective (for ``time``: of the
duration) over the optimum of the problem; ``converged`` when it is <= 1e-2.

Reported figures (``figures``): the integrated weighted squared jerk (rad^2 / s^5) and energy
(N^2 m^2 s) by 4-point Gauss-Legendre quadrature on every smooth piece of a trajectory, from its
own samples (torques by RNEA), for the result and for the TOPP-RA solution stretched to T. The
TOPP-RA path acceleration steps at every grid point, so its joint jerk has impulses there and its
integrated squared jerk is infinite (reported as None); the integral inside its stages is
reported separately.

Modules, each owning one part: ``objectives`` (``optimise``, its checks and result), ``rounds``
(the problem, its attempts on grouped and exact layouts, their rounds; ``MARGINS``,
``MAX_ROUNDS``, ``MAX_REASSIGN``), ``segments`` (pieces into segments of stages; ``MIN_PER_SEGMENT``,
``MAX_POINTS``, ``ASSIGN_TOLERANCE``), ``layout`` (the decision and parameter vectors, the stage
map), ``pieces`` (the path's pieces as polynomials; ``DYNAMICS_DEGREE``), ``build`` (CasADi, the
IPOPT solvers and their cache; ``MAX_ITER``, ``WARM_OPTIONS``), ``solve`` (IPOPT runs, warm starts,
what is accepted), ``figures``, ``cost`` (the predicted time of a solve), ``accuracy`` (the
estimated excess). Tuning constants live in their module; set them there.
"""

from .build import load_backend
from .figures import figures
from .objectives import (
    DEFAULT_STAGES,
    DEFAULT_TIME_FACTOR,
    MAX_STAGES,
    MIN_STAGES,
    OBJECTIVES,
    OptimalResult,
    min_energy,
    min_jerk,
    min_time_jerk_limited,
    optimise,
    rest_to_rest_time,
    weight_vector,
)
from .segments import group_pieces
from .solve import ACCEPTED

__all__ = [
    "ACCEPTED",
    "DEFAULT_STAGES",
    "DEFAULT_TIME_FACTOR",
    "MAX_STAGES",
    "MIN_STAGES",
    "OBJECTIVES",
    "OptimalResult",
    "figures",
    "group_pieces",
    "load_backend",
    "min_energy",
    "min_jerk",
    "min_time_jerk_limited",
    "optimise",
    "rest_to_rest_time",
    "weight_vector",
]
