"""Rooms and walls from planes: proximity graph → Sem-GAT (MC) → communities and walls → tracking.

``detect(scene)`` is the one-shot batch form (no temporal stabilization); ``ConceptDetector.update``
is the online form: call it each time the plane layer changes and it returns what was added, updated
and removed, with ids that stay stable. It keeps the proximity graph and Sem-GAT's Monte-Carlo states
from one step to the next and recomputes only what a change reaches (``graph_update``,
``models.sem_gat_states``), with the same dropout masks at every step: each step finds what ``detect``
finds on that plane set with the same seed. Both locate every room and wall with the Met-GNNs (centroid
and variance, ``concepts.location``); a concept's covariance is ``α·σ²/max(q, ε)`` with q its
(tracked) confidence.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import torch

from f3dsg.concepts.covariance import ALPHA, EPSILON
from f3dsg.concepts.duplicates import NearSegments, near_duplicates
from f3dsg.concepts.location import KnownLocations, Location, Locator
from f3dsg.concepts.pairs import PairClasses, confident_classes, pair_classes, pass_statistics
from f3dsg.concepts.rooms import (
    LINKAGE_THRESHOLD,
    SPREAD_FLOOR,
    agglomerated,
    linkage_components,
    linkage_rooms,
    linkage_weights,
    room_communities,
)
from f3dsg.concepts.tracker import CommunityTracker, TrackerSettings
from f3dsg.concepts.walls import WALL_OVERLAP, wall_overlaps
from f3dsg.errors import InvalidInputError, checked_numbers
from f3dsg.graph import DETECTION_K, SAME_ROOM, SAME_WALL, build_proximity_graph
from f3dsg.graph_update import IncrementalGraph
from f3dsg.models.mc_dropout import MC_PASSES
from f3dsg.models.sem_gat import checked_sampled
from f3dsg.models.sem_gat_states import SemGATStates
from f3dsg.scene import Concept, ConceptGraph, Plane, Scene, check_metres
from f3dsg.sorting import grouped, object_array, rows_of_ids

ROOM_METHODS = ("linkage", "modularity")
MIN_PLANES = 2
"""Fewer planes than this give an empty graph (0 and 1 plane are valid input). Two planes back to back are a
wall when they are all a front end has mapped: they are judged by the wall rule alone (``lone_pair``)."""
CONFIDENCE_DECIMALS = 4
"""Decimals of a tracked concept's confidence. After its input moves, the tracker's EMA moves in its last digits
for some 130 steps, so at full precision an online step on 1,032 planes (10 changed a step) remade, and listed as
updated, 835 of its 890 concepts by step 30; to 4 decimals, 58, those whose confidence really moved."""


@dataclass(frozen=True)
class DetectionSettings:
    """Knobs of one detection step; the defaults were chosen on the validation split (``evaluate.tuning``)."""

    k: int = DETECTION_K
    passes: int = MC_PASSES
    """Monte-Carlo dropout passes of Sem-GAT and of the Met-GNNs (batched forwards; a ``Locator`` handed to
    ``detect`` or ``ConceptDetector`` keeps its own number of passes)."""
    tau_e: float = 0.75
    """Least edge confidence for a same-wall pair to count (and a same-room pair, for ``rooms="modularity"``;
    the default linkage weighs every pair by its spread instead)."""
    resolution: float = 2.5
    """Resolution of greedy modularity (above 1: smaller rooms); only for ``rooms="modularity"``."""
    rooms: str = "linkage"
    """How pairs become rooms: ``"linkage"`` (average linkage of P(same-room) over the proximity graph,
    ``concepts.rooms.linkage_rooms``; chosen on validation: room IoU 0.815 → 0.880 with the former
    Sem-GAT) or ``"modularity"`` (greedy modularity of the pairs confident at ``tau_e``, ``room_communities``)."""
    linkage: float = LINKAGE_THRESHOLD
    """Least weighted mean P(same-room) between two clusters for them to merge (``rooms="linkage"``)."""
    spread_floor: float = SPREAD_FLOOR
    """ε of the linkage's pair weights ``1 / (1 + σ/ε)``, σ the spread of the pair's P(same-room) over the
    MC passes (``concepts.rooms.linkage_weights``); ``math.inf`` weighs every pair alike."""
    wall_overlap: float = WALL_OVERLAP
    """Least signed overlap (m) along the wall of a same-wall pair's two faces (``concepts.walls``): negative,
    faces seen each only in part may be that far apart and still be one wall."""
    alpha: float = ALPHA
    """α of a concept's covariance ``α·σ²/max(q, ε)`` (``concepts.covariance``)."""
    epsilon: float = EPSILON
    """ε of that covariance: the most a doubtful concept is weakened is 1/ε."""
    sampled: str = "decoder"
    """Which of Sem-GAT's layers a Monte-Carlo pass samples (``models.sem_gat.SAMPLED``): the decoder alone
    over hops run once (chosen on validation: score 0.950 against 0.948 with every layer sampled, ECE 0.002
    against 0.006, Sem-GAT 2–4× faster), or ``"all"``, the paper's MC dropout."""
    seed: int = 0

    def __post_init__(self) -> None:
        checked_numbers(self, ("alpha", "epsilon"))
        if self.k < 1 or self.passes < 2:
            raise InvalidInputError(
                f"k must be at least 1 and passes at least 2 (a Monte-Carlo variance), "
                f"got k={self.k}, passes={self.passes}"
            )
        if not 0.0 <= self.tau_e <= 1.0:
            raise InvalidInputError(f"tau_e must lie in [0, 1], got {self.tau_e}")
        if not self.resolution > 0:
            raise InvalidInputError(f"resolution must be positive, got {self.resolution}")
        checked_sampled(self.sampled)
        if self.rooms not in ROOM_METHODS:
            raise InvalidInputError(f"rooms must be one of {', '.join(ROOM_METHODS)}, got {self.rooms!r}")
        if not 0.0 < self.linkage <= 1.0:
            raise InvalidInputError(f"linkage must lie in (0, 1], got {self.linkage}")
        if not self.spread_floor > 0:
            raise InvalidInputError(f"spread_floor must be positive (math.inf: unweighted), got {self.spread_floor}")


class Found(NamedTuple):
    """A room or wall that one detection step found, before tracking."""

    planes: frozenset[int]
    confidence: float
    location: Location


@dataclass(frozen=True)
class Observation:
    """What one detection step found: its rooms and its walls."""

    rooms: list[Found]
    walls: list[Found]


STAGES = ("copies", "graph", "sem-gat", "rooms and walls", "locations", "tracking")
"""The stages of a detection step, as ``StageClock`` times them."""


class StageClock:
    """Seconds per stage (``STAGES``) of one detection step, each lap timed from the one before."""

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(STAGES, 0.0)
        self.last = time.perf_counter()

    def lap(self, stage: str) -> None:
        """The time since the last lap goes to ``stage``."""
        now = time.perf_counter()
        self.seconds[stage] += now - self.last
        self.last = now


def observe(
    model,
    scene: Scene,
    settings: DetectionSettings = DetectionSettings(),
    carried: "IncrementalState | None" = None,
    clock: StageClock | None = None,
) -> Observation:
    """One pass of the pipeline over a plane set, before tracking, storey by storey (``Scene.storeys``; the
    rooms and walls of the lowest first): on one plane of each group of copies (``concepts.duplicates``), the
    others given the same rooms and walls. Sem-GAT scores a freshly built graph, or the pairs that ``carried``
    keeps up to date from the step before (``clock`` times the stages). A plane set that is not in metres is
    refused (``scene.check_metres``)."""
    check_metres(scene)
    clock = StageClock() if clock is None else clock
    storeys = scene.storeys()
    states = [None] * len(storeys) if carried is None else carried.of_storeys(storeys)
    seen = [_observed_storey(model, s, settings, state, clock) for s, state in zip(storeys, states)]
    if len(seen) == 1:
        return seen[0]
    return Observation([r for o in seen for r in o.rooms], [w for o in seen for w in o.walls])


def _observed_storey(
    model, scene: Scene, settings: DetectionSettings, carried: "IncrementalState | None", clock: StageClock
) -> Observation:
    """``observe`` on the planes of one storey."""
    duplicates = near_duplicates(scene, None if carried is None else carried.duplicates)
    kept = duplicates.kept
    clock.lap("copies")
    if len(kept.planes) < MIN_PLANES:
        return Observation([], [])
    if len(kept.planes) == 2:
        found = lone_pair(kept, settings)
    else:
        if carried is None:
            graph = build_proximity_graph(kept, k=settings.k)
            clock.lap("graph")
            probabilities = model.monte_carlo_probabilities(
                graph, passes=settings.passes, seed=settings.seed, sampled=settings.sampled
            )
            clock.lap("sem-gat")
            classes = confident_classes(probabilities, graph.pair_index, settings.tau_e)
        else:
            classes = carried.classes(kept, settings.tau_e, clock)
        found = concepts_from_classes(kept, classes, settings, carried)
    clock.lap("rooms and walls")
    if not duplicates.copies:
        return found
    return Observation(
        [Found(duplicates.rooms(members), q, where) for members, q, where in found.rooms],
        [Found(pair, q, where) for members, q, where in found.walls for pair in duplicates.walls(members)],
    )


def lone_pair(scene: Scene, settings: DetectionSettings) -> Observation:
    """Two planes alone: Sem-GAT, trained on whole floors, has no context to judge them (it scores a lone
    back-to-back pair 0.3–0.4 same-wall), so the wall rule alone decides (``wall_decisions``), with
    confidence 1; two planes are no room."""
    return Observation([], validated_pairs(scene.arrays(), np.array([[0, 1]]), np.ones(1), settings))


def concepts_from_classes(
    scene: Scene, classes: PairClasses, settings: DetectionSettings, carried: "IncrementalState | None" = None
) -> Observation:
    """Rooms and walls from the classes of the graph's pairs (``concepts.pairs``; ``carried``: the rooms of each
    linkage component and the wall of each pair from the step before)."""
    arrays = scene.arrays()
    if carried is None:
        return Observation(found_rooms(arrays, classes, settings), found_walls(arrays, classes, settings))
    return Observation(carried.found_rooms(arrays, classes, settings), carried.found_walls(arrays, classes, settings))


ROOM_SETTINGS = {"linkage": ("linkage", "spread_floor"), "modularity": ("tau_e", "resolution")}
"""The settings that each way of finding rooms reads (walls read only ``tau_e`` and ``wall_overlap``): a grid
over the settings need find rooms only once per distinct value of these."""


def found_rooms(arrays: dict, classes: PairClasses, settings: DetectionSettings) -> list[Found]:
    """Rooms from the pair classes of the planes ``arrays`` (``Scene.arrays``), at the mean of their planes."""
    if settings.rooms == "linkage":
        found = linkage_rooms(
            classes.pairs,
            classes.mean[:, SAME_ROOM],
            settings.linkage,
            linkage_weights(classes.spread[:, SAME_ROOM], settings.spread_floor),
        )
    else:
        found = room_communities(*classes.of_class(SAME_ROOM), resolution=settings.resolution)
    placed = planes_at_their_means(arrays["ids"], arrays["centroids"][:, :2], [members for members, _ in found])
    return [Found(frozenset(planes), q, where) for (planes, where), (_, q) in zip(placed, found)]


def planes_at_their_means(ids, centroids: np.ndarray, groups: list) -> list[tuple[list[int], Location]]:
    """Each group of plane rows as its sorted plane ids and the mean of their 2-D centroids (a concept's classic
    location), all groups' sums in one pass."""
    if not groups:
        return []
    rows = [sorted(group) for group in groups]
    flat = np.fromiter((r for group in rows for r in group), dtype=np.int64)
    counts = np.array([len(group) for group in rows])
    means = np.add.reduceat(centroids[flat], np.cumsum(counts) - counts) / counts[:, None]
    planes = np.asarray(ids)[flat].tolist()
    ends = np.cumsum(counts).tolist()
    return [
        (planes[end - count : end], Location.classic(mean)) for end, count, mean in zip(ends, counts.tolist(), means)
    ]


def found_walls(arrays: dict, classes: PairClasses, settings: DetectionSettings = DetectionSettings()) -> list[Found]:
    """Walls: the confident same-wall pairs that pass the geometric check, at the middle of their overlap."""
    return validated_pairs(arrays, *classes.of_class(SAME_WALL), settings)


def validated_pairs(
    arrays: dict, pairs: np.ndarray, confidence: np.ndarray, settings: DetectionSettings
) -> list[Found]:
    """The pairs of plane rows ``(P, 2)`` of ``arrays`` that pass the wall check, as walls of plane ids."""
    return [wall for wall in wall_decisions(arrays, pairs, confidence, settings) if wall is not None]


def wall_decisions(
    arrays: dict, pairs: np.ndarray, confidence: np.ndarray, settings: DetectionSettings
) -> list[Found | None]:
    """Per pair of plane rows ``(P, 2)`` of ``arrays``: its wall of plane ids if it passes the wall check
    (``walls.wall_overlaps``), at the middle of the overlap, else None."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    centroids, normals, lengths = arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"]
    ok, overlap = wall_overlaps(centroids, normals, lengths, pairs[:, 0], pairs[:, 1], settings.wall_overlap)
    ids, out = arrays["ids"].tolist(), [None] * len(pairs)
    passed = np.flatnonzero(ok)
    for k, (i, j), q, centroid in zip(
        passed.tolist(),
        pairs[passed].tolist(),
        np.asarray(confidence, dtype=float)[passed].tolist(),
        overlap.centroid[passed],
    ):
        out[k] = Found(frozenset((ids[i], ids[j])), q, Location.classic(centroid))
    return out


class IncrementalState:
    """What an online detector carries from one step to the next so that a step redoes only what its change
    reaches, with the results of a full re-detect: the near segments of the copies, the proximity graph
    (``graph_update``), Sem-GAT's states (``models.sem_gat_states``), which pairs are steady, the rooms of each
    linkage component, the wall of each pair, the location of each concept and the concepts made from the
    tracks."""

    def __init__(self, model, settings: DetectionSettings) -> None:
        self.duplicates = NearSegments()
        self.graph = IncrementalGraph(settings.k)
        self.states = SemGATStates(model, settings.passes, settings.seed, settings.sampled)
        self.steady = np.zeros(0, dtype=bool)
        """The pairs ``(P,)`` whose probabilities and planes are as they were at the step before."""
        self.pair_from = np.zeros(0, dtype=np.int64)
        self.row_to_new = np.zeros(0, dtype=np.int64)
        """The previous step's plane rows as rows of this one's (−1: gone)."""
        self.order_kept = False
        """Whether the planes that stayed kept their order (the linkage breaks its ties by row)."""
        self.wall_of_pair = np.full(0, None, dtype=object)
        """Each pair's wall (a ``Found``; None where it is none)."""
        self.component_of_pair = np.zeros(0, dtype=np.int64)
        """Each pair's linkage component (−1: between two), by the step's numbering of the components."""
        self.component_pairs = np.zeros(0, dtype=np.int64)
        self.room_component = np.zeros(0, dtype=np.int64)
        self.room_least = np.zeros(0, dtype=np.int64)
        self.room_found = np.full(0, None, dtype=object)
        """The rooms (``Found``), ordered by their least plane row, with that row and their component."""
        self.mean, self.spread = np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
        """The MC statistics of the pairs (``concepts.pairs.pass_statistics``), carried where they stay."""
        self.locations = KnownLocations()
        self.rooms: dict = {}
        self.walls: dict = {}
        self.model, self.settings = model, settings
        self.storeys: list[tuple[frozenset[int], IncrementalState | None]] = [(frozenset(), None)]
        """Each storey's planes at the step before (kept only for a scene of several) and state, None for this one
        (not itself: that cycle left a dropped detector's states, 125 MB on 5,000 planes, to the cyclic collector).
        This one serves the first storey at the start; the locations and concepts above are the whole scene's."""

    def of_storeys(self, storeys: tuple[Scene, ...]) -> list["IncrementalState"]:
        """A state for each of a scene's storeys, bottom up: the state of the storey of the step before with which it
        shares the most planes, a new one where none is left. Any state gives the numbers of a full re-detect; one
        that held the same planes redoes least."""
        matched = len(storeys) > 1 or len(self.storeys) > 1  # one storey after one: no planes to compare
        planes = [frozenset(s.arrays()["ids"].tolist()) if matched else frozenset() for s in storeys]
        free, states = [(before, self if state is None else state) for before, state in self.storeys], []
        for members in planes:
            shared = [len(members & before) for before, _ in free]
            best = max(range(len(free)), key=shared.__getitem__) if free else None
            states.append(IncrementalState(self.model, self.settings) if best is None else free.pop(best)[1])
        self.storeys = [(members, None if state is self else state) for members, state in zip(planes, states)]
        return states

    def classes(self, scene: Scene, tau_e: float, clock: StageClock) -> PairClasses:
        """The classes of the graph's pairs over the planes of ``scene``, the MC statistics of the pairs that
        Sem-GAT did not recompute carried as they were."""
        arrays = scene.arrays()
        change = self.graph.update(arrays["ids"], arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"])
        clock.lap("graph")
        self.states.update(change)
        clock.lap("sem-gat")
        pairs, renewed = np.ascontiguousarray(change.graph.pair_index.numpy().T), self.states.renewed
        self.steady = (change.pair_from >= 0) & ~renewed & ~change.moved[pairs[:, 0]] & ~change.moved[pairs[:, 1]]
        self.pair_from = change.pair_from
        self.row_to_new = change.node_to
        self.order_kept = bool(np.all(np.diff(change.node_from[change.node_from >= 0]) > 0))
        rows = np.flatnonzero(renewed)
        passes = self.states.probabilities.index_select(0, torch.as_tensor(rows)).transpose(0, 1).contiguous().numpy()
        if len(self.mean):  # every row gathered (np.take: 5x numpy's fancy index here), the renewed ones redone
            was = np.maximum(change.pair_from, 0)
            mean, spread = np.take(self.mean, was, axis=0), np.take(self.spread, was, axis=0)
        else:
            mean, spread = np.empty((len(pairs), 3), passes.dtype), np.empty((len(pairs), 3), passes.dtype)
        mean[rows], spread[rows] = pass_statistics(passes)
        self.mean, self.spread = mean, spread
        return pair_classes(pairs, mean, spread, tau_e)

    def found_rooms(self, arrays: dict, classes: PairClasses, settings: DetectionSettings) -> list[Found]:
        """``found_rooms``, with the linkage redone only for the components that changed: a component whose pairs
        are all steady and are all the pairs of one component of the step before (and whose planes kept their
        order) has the rooms it had."""
        if settings.rooms != "linkage" or not len(classes.pairs):
            self.component_of_pair = np.full(len(classes.pairs), -1)
            return found_rooms(arrays, classes, settings)
        pairs, same_room = classes.pairs, classes.mean[:, SAME_ROOM]
        weights = linkage_weights(classes.spread[:, SAME_ROOM], settings.spread_floor)
        component, inside = linkage_components(pairs, same_room, settings.linkage)
        rows = np.flatnonzero(inside)
        rows, labels, starts = grouped(rows, component[pairs[rows, 0]])
        counts = np.diff(np.append(starts, len(rows)))
        of_pair = np.full(len(pairs), -1)
        of_pair[rows] = np.repeat(np.arange(len(starts)), counts)
        was = np.full(len(rows), -1)
        carried = self.pair_from[rows] >= 0
        if len(self.component_of_pair):
            was[carried] = self.component_of_pair[self.pair_from[rows][carried]]
        kept = np.zeros(len(starts), dtype=bool)
        first = np.minimum.reduceat(was, starts) if len(starts) else starts
        if len(starts) and self.order_kept:
            kept = np.logical_and.reduceat(self.steady[rows], starts) & (first >= 0)
            kept &= first == np.maximum.reduceat(was, starts)
            kept[kept] &= self.component_pairs[first[kept]] == counts[kept]
        new_component = np.full(len(self.component_pairs), -1)
        new_component[first[kept]] = np.flatnonzero(kept)
        kept_rooms = np.flatnonzero(new_component[self.room_component] >= 0)
        component_of = [new_component[self.room_component[kept_rooms]]]
        least, found = [self.row_to_new[self.room_least[kept_rooms]]], [self.room_found[kept_rooms]]
        changed = np.flatnonzero(~kept)
        if len(changed):
            redo = np.concatenate([rows[starts[c] : starts[c] + counts[c]] for c in changed])
            made = agglomerated(
                pairs[redo], same_room[redo], weights[redo], settings.linkage, component[pairs[redo, 0]]
            )
            placed = planes_at_their_means(arrays["ids"], arrays["centroids"][:, :2], [m for m, _ in made])
            number = np.full(component.max() + 1, -1)
            number[labels[starts]] = np.arange(len(starts))
            made_least = np.array([min(members) for members, _ in made], dtype=np.int64)
            least.append(made_least)
            component_of.append(number[component[made_least]])
            found.append(object_array([Found(frozenset(p), q, w) for (p, w), (_, q) in zip(placed, made)]))
        least = np.concatenate(least)
        order = np.argsort(least)
        self.component_of_pair, self.component_pairs = of_pair, counts
        self.room_least, self.room_component = least[order], np.concatenate(component_of)[order]
        self.room_found = np.concatenate(found)[order]
        return self.room_found.tolist()

    def found_walls(self, arrays: dict, classes: PairClasses, settings: DetectionSettings) -> list[Found]:
        """``found_walls``, with the wall check redone only for the pairs that are not steady: a steady pair has
        the class, confidence and planes it had, so it is the wall it was (or still fails the check)."""
        candidates = np.flatnonzero(classes.classes == SAME_WALL)
        steady = self.steady[candidates]
        decided = np.full(len(candidates), None, dtype=object)
        decided[steady] = self.wall_of_pair[self.pair_from[candidates[steady]]]
        rows = candidates[~steady]
        decided[~steady] = object_array(wall_decisions(arrays, classes.pairs[rows], classes.confidence[rows], settings))
        self.wall_of_pair = np.full(len(classes.pairs), None, dtype=object)
        self.wall_of_pair[candidates] = decided
        return decided[np.not_equal(decided, None)].tolist()


def located(
    found: Observation, scene: Scene, locator: Locator, seed: int = 0, known: KnownLocations | None = None
) -> Observation:
    """The same rooms and walls with Met-GNN locations (one batched MC forward per concept type); with
    ``known``, only the concepts whose locations it does not hold are located."""
    arrays = scene.arrays()
    planes = arrays["centroids"][:, :2], arrays["normals"], arrays["lengths"]
    known = KnownLocations() if known is None else known
    known.step(arrays["ids"], np.column_stack(planes))
    out = []
    for kind, concepts in (("room", found.rooms), ("wall", found.walls)):
        where = known.held(kind, concepts)
        missing = [k for k, held in enumerate(where) if held is None]
        members = [sorted(concepts[k].planes) for k in missing]
        flat = rows_of_ids(arrays["ids"], [plane for m in members for plane in m])
        rows = np.split(flat, np.cumsum([len(m) for m in members[:-1]])) if members else []
        for k, location in zip(missing, locator.locate(kind, rows, *planes, seed=seed)):
            where[k] = Found(concepts[k].planes, concepts[k].confidence, location)
        known.keep(kind, where)
        out.append(where)
    return Observation(*out)


def make_concept(
    concept_id: int,
    planes,
    confidence: float,
    location: Location,
    alpha: float = ALPHA,
    epsilon: float = EPSILON,
    was: Concept | None = None,
) -> Concept:
    """A concept at ``location``, its confidence clipped to [0, 1] and its covariance following from both
    (``was``: the same concept, id, planes and centroid, at another confidence: only the new belief is checked)."""
    confidence = float(min(max(confidence, 0.0), 1.0))
    variances = location.variances(confidence, alpha, epsilon)
    if was is not None:
        return was.believed(variances, confidence)
    x, y = location.centroid.tolist()
    sx, sy = variances
    return Concept(concept_id, tuple(sorted(planes)), (x, y), ((sx, 0.0), (0.0, sy)), confidence)


def tracked_concepts(
    tracker: CommunityTracker,
    planes: frozenset[int],
    settings: DetectionSettings = DetectionSettings(),
    known: dict | None = None,
) -> tuple[Concept, ...]:
    """A tracker's current nodes as concepts, with their track ids and tracked confidences (to
    ``CONFIDENCE_DECIMALS``). A node missed this step keeps its last members and location; members that are no
    longer among ``planes`` (merged or removed by the SLAM front end) are left out, and a node left with fewer than
    two planes is not a concept. Its centroid stays the one located from its last observed planes until it is seen
    again.
    ``known`` keeps the concepts made from call to call, by track: a node whose members and confidence are as
    they were, at the same location (the one object ``KnownLocations`` keeps while its planes stay put), is the
    same concept, not made (and checked) again."""
    out, used = [], {}
    rows = tracker.node_rows()
    for track, members, where, confidence in zip(
        tracker.ids[rows].tolist(),
        tracker.members[rows].tolist(),
        tracker.payloads[rows].tolist(),
        tracker.confidence[rows].round(CONFIDENCE_DECIMALS).tolist(),
    ):
        if not members <= planes:  # no copy when all are present
            members = members & planes
        if len(members) >= 2:
            made = None if known is None else known.get(track)
            same_place = made is not None and made[2] is where and (made[0] is members or made[0] == members)
            if not same_place or made[1] != confidence:
                was = made[3] if same_place else None
                concept = make_concept(track, members, confidence, where, settings.alpha, settings.epsilon, was)
                made = (members, confidence, where, concept)
            used[track] = made
            out.append(made[3])
    if known is not None:
        known.clear()
        known.update(used)
    return tuple(out)


def _shipped_sem_gat():
    from f3dsg.models.loading import load_sem_gat

    return load_sem_gat()


def detect(
    scene: Scene, model=None, settings: DetectionSettings = DetectionSettings(), locator: Locator | None = None
) -> ConceptGraph:
    """Rooms and walls of one plane set (batch, no temporal stabilization), located by the Met-GNNs."""
    model = _shipped_sem_gat() if model is None else model
    found = located(observe(model, scene, settings), scene, locator or Locator(passes=settings.passes), settings.seed)
    return ConceptGraph(
        tuple(make_concept(k, *room, settings.alpha, settings.epsilon) for k, room in enumerate(found.rooms)),
        tuple(make_concept(k, *wall, settings.alpha, settings.epsilon) for k, wall in enumerate(found.walls)),
    )


@dataclass(frozen=True)
class ConceptDiff:
    """Changes of the concept graph in one update, by concept id."""

    added: ConceptGraph
    updated: ConceptGraph
    removed: ConceptGraph


@dataclass
class ConceptDetector:
    """Online detection with temporal stabilization; ``graph`` is the current concept graph."""

    model: object = None
    settings: DetectionSettings = field(default_factory=DetectionSettings)
    tracking: TrackerSettings = field(default_factory=TrackerSettings)
    locator: Locator | None = None
    incremental: bool = True
    """Keep the graph, Sem-GAT's states and the concepts' locations from step to step (the same detections
    as ``False``, a full re-detect at every step, in a fraction of the time)."""

    def __post_init__(self) -> None:
        self.model = _shipped_sem_gat() if self.model is None else self.model
        if self.locator is None:
            self.locator = Locator(passes=self.settings.passes)
        self.room_tracks = CommunityTracker(self.tracking)
        self.wall_tracks = CommunityTracker(self.tracking)
        self.graph = ConceptGraph()
        self.found: Observation | None = None
        """The last update's rooms and walls as detected, before tracking (None before the first)."""
        self.stage_seconds: dict[str, float] = {}
        """The last update's seconds per stage (``STAGES``)."""
        self.carried = IncrementalState(self.model, self.settings) if self.incremental else None
        self.scene: Scene | None = None
        """The last update's plane set."""

    def update(self, planes: Scene | list[Plane]) -> ConceptDiff:
        """Detect on the current plane set, track, and return what changed since the last update."""
        scene = planes if isinstance(planes, Scene) else Scene(tuple(planes))
        if self.scene is not None:
            scene.reuse_arrays(self.scene)
        self.scene = scene
        settings, carried = self.settings, self.carried
        locations, rooms, walls = (None,) * 3 if carried is None else (carried.locations, carried.rooms, carried.walls)
        clock = StageClock()
        observed = observe(self.model, scene, settings, carried, clock)
        found = located(observed, scene, self.locator, settings.seed, locations)
        clock.lap("locations")
        self.found = found
        self.room_tracks.update(found.rooms)
        self.wall_tracks.update(found.walls)
        before = self.graph
        present = frozenset(scene.arrays()["ids"].tolist())
        self.graph = ConceptGraph(
            tracked_concepts(self.room_tracks, present, settings, rooms),
            tracked_concepts(self.wall_tracks, present, settings, walls),
        )
        changes = graph_changes(before, self.graph)
        clock.lap("tracking")
        self.stage_seconds = clock.seconds
        return changes


def graph_changes(before: ConceptGraph, after: ConceptGraph) -> ConceptDiff:
    """What was added, updated (same id, anything else changed) and removed between two concept graphs."""
    rooms = _changes(before.rooms, after.rooms)
    walls = _changes(before.walls, after.walls)
    return ConceptDiff(*(ConceptGraph(r, w) for r, w in zip(rooms, walls)))


def _changes(before: tuple[Concept, ...], after: tuple[Concept, ...]):
    """``(added, updated, removed)`` concepts between two versions, matched by id (a concept carried as the same
    object is not compared, and one whose confidence moved, most of an online step's, is updated without comparing
    its other fields: 0.8 → 0.1 µs a concept)."""
    old = {c.id: c for c in before}
    new = {c.id: c for c in after}
    return (
        tuple(c for i, c in new.items() if i not in old),
        tuple(
            c
            for i, c in new.items()
            if i in old and c is not old[i] and (c.confidence != old[i].confidence or c != old[i])
        ),
        tuple(c for i, c in old.items() if i not in new),
    )
