"""Segments of stages along the path's pieces: which pieces form a segment, how many stages and
collocation points it gets, and which piece each collocation point is evaluated on.

P path pieces, G segments, N stages, K collocation points per stage; r the chord length along the
path (core.topp's unit). A segment's end nodes are pinned to knots of the path and its stages are
of equal duration. A piece that lasts at least ``MIN_PER_SEGMENT`` stages (of TOPP-RA's time
rescaled to the total time T, at N stages in T) is a segment of its own; consecutive shorter pieces
are grouped into one segment until it lasts that long (``group_pieces``); a blended path's short
blends are not grouped but are segments of their own (``Segments.create``). N_g stages per
segment, in proportion to its time (``allocate_stages``): the stage count stays about N however
many pieces the path has (a task-space path has one per IK point), but for the stages short
blends take. In a segment of
several pieces q''' steps at every knot of a cubic path, so where jerk matters the stages get
more collocation points (``collocation_points``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .layout import Variables, collocation_fractions

MIN_PER_SEGMENT = 3  # stages per segment at least (on a layout with short blends, see Segments.create)
# A short blend (see Segments.create): at least this many stages, and every stage of its layout
# this many collocation points.
BLEND_STAGES = 2
BLEND_POINTS = 5
ASSIGN_TOLERANCE = 0.02  # of a piece's length: a point this close outside its piece stays on it
POINTS_PER_PIECE = 1  # collocation points per path piece at least, on average, in grouped segments
MAX_POINTS = 5  # collocation points per stage at most (beyond it, grouped segments get more stages)


def group_pieces(durations: np.ndarray, N: int, breaks=(), alone=()) -> np.ndarray:
    """Segments of consecutive path pieces: the first piece of every segment and P at the end
    ((G+1,) indices). With warm-start piece durations (P,) and N stages of about equal duration h,
    a piece lasting at least MIN_PER_SEGMENT h is a segment alone; shorter neighbours are grouped
    until the group lasts that long (a short rest joins the last group). A segment always starts
    at each piece index in ``breaks`` (the path's corners, where the motion stops), and every
    piece in ``alone`` is a segment of its own (a blended path's blends: see ``Segments.create``)."""
    P = durations.size
    alone = set(int(a) for a in alone)
    breaks = set(int(b) for b in breaks) | alone | {a + 1 for a in alone if a + 1 < P}
    need = segment_time(durations, N)
    first, acc = [0], 0.0
    for p, d in enumerate(durations):
        if acc > 0 and (d >= need or p in breaks):  # a long piece stays alone; a corner ends a group
            first.append(p)
            acc = 0.0
        acc += d
        if acc >= need and p + 1 < P:
            first.append(p + 1)
            acc = 0.0
    if len(first) > 1 and acc < need and durations[first[-1]:].max() < need and first[-1] not in breaks:
        if durations[first[-2]:first[-1]].max() < need:  # do not add the rest to a long piece
            first.pop()
    return np.array(first + [P])


def segment_time(durations: np.ndarray, N: int) -> float:
    """The least duration of a segment: MIN_PER_SEGMENT of N stages of equal duration over the
    pieces' ``durations``."""
    return MIN_PER_SEGMENT * float(durations.sum()) / N


def short_pieces(durations: np.ndarray, N: int, pieces) -> np.ndarray:
    """Those of ``pieces`` (indices) shorter than ``segment_time``: the ones ``group_pieces`` groups."""
    pieces = np.asarray(pieces, dtype=int)
    return pieces[durations[pieces] < segment_time(durations, N)]


def allocate_stages(N: int, durations: np.ndarray, least: np.ndarray | None = None) -> np.ndarray:
    """Stages per segment (G,): ``least`` each (default MIN_PER_SEGMENT), the rest in proportion to
    the durations (largest remainders), summing to max(N, sum of ``least``) so solvers can be reused
    across paths."""
    least = np.full(durations.size, MIN_PER_SEGMENT) if least is None else least
    extra = max(N - int(least.sum()), 0)
    share = extra * durations / durations.sum()
    n_g = np.floor(share).astype(int)
    n_g[np.argsort(share - n_g)[::-1][: extra - n_g.sum()]] += 1
    return n_g + least


def collocation_points(n_g: np.ndarray, pieces: np.ndarray) -> tuple[np.ndarray, int]:
    """Collocation points per stage K (odd, 3 .. MAX_POINTS) so that every segment of several
    pieces has about POINTS_PER_PIECE points per piece, and the stages per segment, raised
    where even MAX_POINTS would give fewer: (n_g (G,), K). Segments of one piece: K = 3."""
    multi = pieces > 1
    if not multi.any():
        return n_g, 3
    need = POINTS_PER_PIECE * pieces[multi] / n_g[multi]  # intervals per stage
    K = int(max(min(2 * np.ceil(need.max() / 2) + 1, MAX_POINTS), 3))
    n_g = n_g.copy()
    n_g[multi] = np.maximum(n_g[multi], np.ceil(POINTS_PER_PIECE * pieces[multi] / (K - 1)).astype(int))
    return n_g, K


@dataclass(frozen=True)
class Segments:
    """Stages per segment ``n_g`` (G,), the segment of every stage ``seg`` (N,), knots in r
    (P+1,), the first path piece of every segment and P at the end ``first`` (G+1,)."""

    n_g: np.ndarray
    seg: np.ndarray
    knots_r: np.ndarray
    first: np.ndarray
    points: int = 3  # collocation points per stage (odd)

    @classmethod
    def create(cls, durations: np.ndarray, N: int, knots_r: np.ndarray, breaks=(), group: bool = True,
               jerky: bool = False, blends=()) -> Segments:
        """The segments of pieces of (warm-start) durations (P,) at about N stages: grouped
        (``group_pieces``, a segment starting at every piece in ``breaks``) or one per piece.
        ``jerky`` (the jerk objective or a jerk limit): q''' of every piece matters, and steps at
        each knot of a cubic path: more collocation points per stage where a segment has several
        pieces; else start, middle and end.

        ``blends`` (grouped only): a blended path's blends, where it curves (q'' is 0 on its lines).
        Grouped with lines into stages of equal duration, a blend shorter than MIN_PER_SEGMENT
        stages had a point or two somewhere inside, not where q'' peaks, and the points moved from
        piece to piece as the solution moved (14-20 re-assigned a solve): on a 20-waypoint Panda
        walk the dense check read 6.8 x the acceleration limit after 4 solves, 4.9 x after 6, and
        the request ran out of its budget. Such a blend is a segment of its own (its ends are
        nodes, its points stay on it) of BLEND_STAGES stages at least, every other piece shorter
        than MIN_PER_SEGMENT stages (the lines between blends, a short first or last line) of 1
        (on a line the joint acceleration is q' s'', linear in a stage), and every stage gets
        BLEND_POINTS points (with 3, the largest acceleration ratio fell by only ~3 x a round:
        2.17, 1.37, 1.033, 1.009, 1.0034, 1.0012, all 6 rounds spent; with 5: 1.0225, 1.0026, then
        feasible)."""
        short = short_pieces(durations, N, blends) if group else np.zeros(0, dtype=int)
        first = group_pieces(durations, N, breaks, short) if group else np.arange(durations.size + 1)
        seg_t = np.add.reduceat(durations, first[:-1])
        least = None
        if short.size:
            single = np.diff(first) == 1
            brief = seg_t < segment_time(durations, N)
            least = np.where(single & np.isin(first[:-1], short), BLEND_STAGES,
                             np.where(single & brief, 1, MIN_PER_SEGMENT))
        n_g = allocate_stages(N, seg_t, least)
        n_g, K = collocation_points(n_g, np.diff(first)) if jerky else (n_g, 3)
        K = max(K, BLEND_POINTS) if short.size else K
        return cls(n_g, np.repeat(np.arange(n_g.size), n_g), knots_r, first, K)

    @property
    def grouped(self) -> bool:
        """Whether a segment has several pieces."""
        return bool(np.any(np.diff(self.first) > 1))

    def same_layout(self, other: Segments) -> bool:
        """Whether ``other`` has the same segments, stages per segment and collocation points."""
        return (np.array_equal(self.first, other.first) and np.array_equal(self.n_g, other.n_g)
                and self.points == other.points)

    @property
    def stages(self) -> int:
        return int(self.seg.size)

    @property
    def variables(self) -> Variables:
        """The layout of the NLP's decision vector on these stages."""
        return Variables(self.stages)

    @property
    def bounds(self) -> np.ndarray:
        """Node indices (G+1,) at which the path passes the knots that end segments."""
        return np.concatenate(([0], np.cumsum(self.n_g)))

    def stage_durations(self, durations: np.ndarray) -> np.ndarray:
        """(N,) every stage's duration when the pieces last ``durations`` (P,): a segment's time in
        equal parts."""
        return (np.add.reduceat(durations, self.first[:-1]) / self.n_g)[self.seg]

    def nodes_starting(self, pieces) -> np.ndarray:
        """The nodes at which a segment starts with one of ``pieces`` (piece indices, e.g. the corners)."""
        return self.bounds[np.isin(self.first, pieces)]

    def same_segment(self) -> np.ndarray:
        """(N-1,) 1.0 where stages k and k+1 are of one segment (their durations are equal), else 0."""
        return (self.seg[1:] == self.seg[:-1]).astype(float)

    def node_ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds (N+1,) each of r at the nodes: a node inside a segment stays in
        it, a node that ends segments is pinned to its knot."""
        G = self.n_g.size
        nodes_seg = np.concatenate((self.seg, [G - 1]))
        lo = self.knots_r[self.first[nodes_seg]].copy()
        hi = self.knots_r[self.first[nodes_seg + 1]].copy()
        lo[self.bounds] = hi[self.bounds] = self.knots_r[self.first]
        return lo, hi

    def point_positions(self, x: np.ndarray) -> np.ndarray:
        """r (N, K) at every stage's collocation points, from the decision vector x."""
        return self.variables.positions(x, collocation_fractions(self.points))

    def assign(self, r: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
        """The path piece (N, K) of every collocation point at r (N, K), within its stage's
        segment. With ``current``: ``current`` itself when no point lies beyond its piece by more
        than ``ASSIGN_TOLERANCE`` of the piece's length (there the piece's polynomial still gives
        the path's one-sided values at the knot to that accuracy), else the new assignment."""
        lo = self.first[self.seg][:, None]
        hi = self.first[self.seg + 1][:, None] - 1
        p = np.clip(np.searchsorted(self.knots_r, r, side="right") - 1, lo, hi)
        if current is None:
            return p
        length = np.diff(self.knots_r)[current]
        out = np.maximum(self.knots_r[current] - r, r - self.knots_r[current + 1])
        return current if (out <= ASSIGN_TOLERANCE * length).all() or np.array_equal(p, current) else p
