"""Walls: confident same-wall pairs that pass a geometric check.

Two planes are the two faces of one wall when their normals are antiparallel (within
``MAX_ANTIPARALLEL_DEG``), they overlap along the wall by at least ``min_overlap`` (signed: a negative value
lets two faces that were each seen only in part be up to that far apart along the wall, as the ground truth
counts them: docs/method.md §2), and the gap between them, measured at the middle of the shared part (or of the
space between their near ends), one behind the other along its normal, lies in ``THICKNESS_RANGE``.

The gap is measured where the two faces overlap, not at the planes' centroids: a front end's normals
are off by a few degrees, and at a centroid metres away along the wall that tilt alone moves the gap by
tens of centimetres (putting a thin wall's other face in front, a thick wall's beyond its bound). It may
go down to ``MIN_GAP``: position noise of 3–5 cm on each face can turn a 0.1 m wall into a small negative
gap, and up to ``MAX_GAP``, a little over the thickest wall, for the same reason. How these bounds were
chosen, with the validation numbers: ``docs/experiments.md`` and the detection report.
"""

from __future__ import annotations

import math

import numpy as np

from f3dsg.floorplan.ground_truth import MIN_OVERLAP
from f3dsg.geometry import MAX_WALL_THICKNESS, FacingOverlap, facing_overlap

MAX_ANTIPARALLEL_DEG = 30.0
"""Most angle (degrees) between one face's normal and the other's reversed. A robot-run map's short planes (a wall
end, a jamb: 0.3–0.5 m of scan) come out 20–30° off; at 20° their walls failed the check (47 of the 73 GT walls
of 59 validation R2V robot-run maps that it refused). At 30°, validation walls IoU on robot-run maps R2V 0.746
→ 0.765, rect 0.927 → 0.947, the mean over ten sets 0.925 → 0.930, and on corrupted plans the same to four places;
40° gained 0.001 more and cost corrupted non-manhattan 0.001."""
MIN_GAP = -0.1
"""Least gap (m) between the two faces at their overlap: a thin wall's faces under position noise can come out
slightly in front of each other; two planes facing each other more than this apart are across free space."""
MAX_GAP = MAX_WALL_THICKNESS + 0.05
"""Most gap (m) between the two faces at their overlap: the same noise on the faces of a 0.6 m wall puts them up to
0.67 m apart (chosen on validation among 0.6–0.8 m: R2V plans at walls 0.05–0.6 m, walls IoU 0.908 → 0.924 against
0.6 m, where every one of their GT walls the check rejected lay 0.60–0.67 m apart; R2V's 0.12 m walls 0.939 → 0.937)."""
THICKNESS_RANGE = (MIN_GAP, MAX_GAP)
"""Accepted gap between the two faces at the middle of their overlap (m); thicker is not one wall."""
WALL_OVERLAP = -2.0
"""Detection's least signed overlap (m): two faces seen each only in part may be up to 2 m apart along the wall
and still be one wall, as the ground truth counts them (chosen by ``f3dsg tune``; the geometric baseline keeps the
ground truth's ``MIN_OVERLAP``)."""


def wall_overlaps(
    centroids: np.ndarray,
    normals: np.ndarray,
    lengths: np.ndarray,
    i: np.ndarray,
    j: np.ndarray,
    min_overlap: float = MIN_OVERLAP,
) -> tuple[np.ndarray, FacingOverlap]:
    """Which pairs ``(i[k], j[k])`` can be the two faces of one wall ``(K,)``, and how they overlap (a's
    overlap, the gap behind a, and the middle of the shared part halfway between the faces).

    ``min_overlap`` is the least signed overlap along the wall (m): positive, the faces must share that much;
    negative, they may be that far apart, as two faces seen each only in part."""
    ci, ni, li, cj, nj, lj = centroids[i], normals[i], lengths[i], centroids[j], normals[j], lengths[j]
    fo, back = facing_overlap(ci, ni, li, cj, nj, lj), facing_overlap(cj, nj, lj, ci, ni, li)
    facing = np.einsum("ij,ij->i", ni, nj)
    lo, hi = THICKNESS_RANGE
    with np.errstate(divide="ignore", invalid="ignore"):
        gap, back_gap = _gap_at_overlap(fo, ci, ni, cj, nj, facing), _gap_at_overlap(back, cj, nj, ci, ni, facing)
        ok = (
            (facing <= -math.cos(math.radians(MAX_ANTIPARALLEL_DEG)))
            & (np.minimum(fo.overlap, back.overlap) - np.maximum(fo.separation, back.separation) >= min_overlap)
            & (lo <= gap)
            & (gap <= hi)
            & (lo <= back_gap)
            & (back_gap <= hi)
        )
    return ok, FacingOverlap(fo.overlap, gap, 0.5 * (fo.centroid + back.centroid), fo.separation)


def _gap_at_overlap(fo: FacingOverlap, centroid_a, normal_a, centroid_b, normal_b, facing) -> np.ndarray:
    """How far b lies behind a along a's normal (m), at the middle of their shared part ``fo`` (in a's frame),
    per row; ``facing = normal_a · normal_b`` must be far from 0 where the result is used."""
    along_a = np.einsum("ij,ij->i", fo.centroid - centroid_a, normal_a)
    on_a = fo.centroid - normal_a * along_a[:, None]
    return np.einsum("ij,ij->i", on_a - centroid_b, normal_b) / facing
