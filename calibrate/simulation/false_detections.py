"""False detections, the way a real ArUco detector errs (``SimulationSettings.false_kind``;
``false_positive_rate`` is the fraction of *all* detections that are false):

- ``random``: a valid id at a random point where the target is seen, more than
  0.3 m from its point (the paper's false detections); added;
- ``wrong-id``: a real detection (pixel, corners, noise) decoded as another
  id, a bit error. Each point has one confusable id (nearest in Hamming
  distance, 90 % of its misreads; the next nearest the rest) and its own misread
  probability (heavy-tailed over points, at most 50 % while F allows), so the
  misreads of marker A form a tight cluster at A's true position under id B, a
  second cluster for B that the per-marker k-sigma rule does not see as a
  tail. Replaces the detection;
- ``duplicate``: a ghost, as a reflection in the camera's cover window makes: a
  second detection of a visible point in the same frame under the same id,
  displaced by one session-wide image offset (5..30 px, +-30 % per frame),
  its quad rescaled by 0.9..1.1, fresh pixel noise. Added; close enough to the
  real one to stay inside the marker's spread before calibration;
- ``mix``: a third of each.

They work on :class:`calibrate.simulation.sightings.Sightings` (with or without
corners) of a target given as :class:`calibrate.simulation.projection.KnownPoints`
(its ``area`` for random ones, its ``codes`` for wrong ids).
"""

from __future__ import annotations

import math

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.simulation.projection import KnownPoints
from calibrate.simulation.sightings import TRUE_KIND, Sightings
from ipm.camera import CameraModel
from ipm.ground import ground_to_pixels
from robot_description.model import CameraPoses

#: The kinds of false detection the simulator makes (see the module docstring).
FALSE_KINDS = ("wrong-id", "random", "duplicate", "mix")

#: Share of each kind of false detection for SimulationSettings.false_kind.
_FALSE_SHARES: dict[str, dict[str, float]] = {
    "random": {"random": 1.0},
    "wrong-id": {"wrong-id": 1.0},
    "duplicate": {"duplicate": 1.0},
    "mix": {"wrong-id": 1 / 3, "duplicate": 1 / 3, "random": 1 / 3},
}
_PRIMARY_CONFUSION = 0.9  # share of a marker's misreads that go to its most confusable id
_MAX_MISREAD = 0.5  # per-marker misread probability cap: the right decode still wins on it
_GHOST_PX = (5.0, 30.0)  # range of the session's ghost offset [px]
_FAR_M = 0.3  # a random false detection is at least this far from its point's position [m]


def add_false_detections(
    sightings: Sightings,
    target: KnownPoints,
    camera: CameraModel,
    poses: CameraPoses,
    rng: np.random.Generator,
    *,
    kind: str,
    rate: float,
    noise_px: float,
) -> Sightings:
    """The true ``sightings`` (N,) with false ones of ``kind`` made from or added to them,
    ``rate`` of all (wrong ids in place, the others after the true ones, in their order).

    ``poses``: the camera's (rows of ``sightings.frame_rows``); ``noise_px``: a ghost's
    fresh pixel noise [px]. Sightings without corners get false ones without corners.
    """
    counts = _false_counts(kind, rate, len(sightings))
    frame_rows, marker_ids, pixels, corners = (
        sightings.frame_rows, sightings.ids, sightings.pixels, sightings.corners,
    )  # fmt: skip
    kinds = sightings.kinds.copy()
    if counts.get("wrong-id"):
        chosen, ids, turned = _wrong_ids(counts["wrong-id"], marker_ids, corners, target, rng)
        marker_ids = marker_ids.copy()
        marker_ids[chosen] = ids
        if corners is not None:
            corners = corners.copy()
            corners[chosen] = turned
        kinds[chosen] = "wrong-id"
    rows, ids, px, quads, new_kinds = [frame_rows], [marker_ids], [pixels], [corners], [kinds]
    if counts.get("duplicate"):
        # the ghost of a marker read correctly (a misread one would be two false ones)
        candidates = np.flatnonzero(kinds == TRUE_KIND)
        source, g_pixels, g_corners = _ghosts(
            counts["duplicate"], candidates, frame_rows, pixels, corners,
            len(poses.t_world_camera), camera, noise_px, rng,
        )  # fmt: skip
        rows.append(frame_rows[source])
        ids.append(marker_ids[source])
        px.append(g_pixels)
        quads.append(g_corners)
        new_kinds.append(np.full(len(source), "duplicate"))
    n_random = counts.get("random", 0)
    if n_random:
        f_rows, f_ids, f_pixels = _random_detections(n_random, target, camera, poses, rng)
        rows.append(f_rows)
        ids.append(f_ids)
        px.append(f_pixels)
        quads.append(None if corners is None else _random_quads(f_pixels, rng))
        new_kinds.append(np.full(n_random, "random"))
    if len(rows) == 1:
        return Sightings(frame_rows, marker_ids, pixels, corners, kinds)
    return Sightings(
        np.concatenate(rows),
        np.concatenate(ids),
        np.concatenate(px),
        None if corners is None else np.concatenate(quads),
        np.concatenate(new_kinds),
    )


def _random_quads(pixels: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(n, 4, 2) corners [px] of random false detections at ``pixels`` (n, 2): each corner
    3 px (s.d.) from the centre."""
    return pixels[:, None, :] + rng.normal(0.0, 3.0, (len(pixels), 4, 2))


def _false_counts(kind: str, rate: float, n_true: int) -> dict[str, int]:
    """How many false detections of each kind make ``rate`` of all detections false.

    Wrong ids replace true detections, the others are added: with the share
    ``a`` of added kinds, ``k = rate * (n_true + a k)``.
    """
    shares = _FALSE_SHARES[kind]
    added = sum(share for name, share in shares.items() if name != "wrong-id")
    total = rate / (1.0 - rate * added) * n_true
    return {name: int(round(total * share)) for name, share in shares.items()}


def _random_detections(
    n: int, target: KnownPoints, camera: CameraModel, poses: CameraPoses, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n wrong detections: valid ids at pixels where the target's area is seen, far from
    their point. Returns (n,) frame rows, (n,) ids and (n, 2) pixels."""
    if target.area is None:
        raise CalibrationError("simulate: --false-kind random needs the target's area")
    frames, ids, pixels = [], [], []
    x_low, x_high, y_low, y_high = target.area
    while len(frames) < n:
        batch = max(64, 4 * (n - len(frames)))
        pose_index = rng.integers(0, len(poses.t_world_camera), batch)
        ground = np.column_stack(
            [
                rng.uniform(x_low, x_high, batch),
                rng.uniform(y_low, y_high, batch),
                np.zeros(batch),
            ]
        )
        px, valid = ground_to_pixels(
            camera, poses.R_world_camera, poses.t_world_camera, ground, pose_index
        )
        point = rng.integers(0, len(target.ids), batch)
        far = np.linalg.norm(target.positions[point] - ground[:, :2], axis=1) > _FAR_M
        inside = valid & far & (px[:, 0] >= 0) & (px[:, 0] <= camera.width - 1)
        inside &= (px[:, 1] >= 0) & (px[:, 1] <= camera.height - 1)
        frames.extend(pose_index[inside].tolist())
        ids.extend(target.ids[point[inside]].tolist())
        pixels.extend(px[inside].tolist())
    return np.array(frames[:n]), np.array(ids[:n]), np.array(pixels[:n]).reshape(-1, 2)


def _confusable_ids(codes: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(M, 2) rows of the points each (M, B, B) code is misread as (most, next most
    confusable), and (M, 2) the quarter turns at which that code matches theirs.

    Confusable = fewest differing code bits over the four rotations, ties broken
    at random: a bit error turns a code into a near one.
    """
    n_points = len(codes)
    turned = np.stack([np.rot90(codes, k, axes=(1, 2)) for k in range(4)], axis=1)  # (M, 4, B, B)
    bits = codes.reshape(n_points, 1, 1, -1)
    distance = (bits != turned.reshape(1, n_points, 4, -1)).sum(axis=-1)  # (M, M, 4)
    nearest, turns = distance.min(axis=-1).astype(float), distance.argmin(axis=-1)
    nearest[np.arange(n_points), np.arange(n_points)] = np.inf
    order = np.argsort(nearest + rng.uniform(0.0, 0.5, nearest.shape), axis=1)[:, :2]
    return order, np.take_along_axis(turns, order, axis=1)


def _misread(point_rows: np.ndarray, n_points: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) indices into ``point_rows`` (N,) of the detections decoded as a wrong id.

    Each point gets a misread probability ``p_m = min(_MAX_MISREAD, s * w_m)``
    with heavy-tailed weights ``w_m`` (Gamma(0.5): most markers are rarely
    misread, a few often, which makes their wrong-id clusters dense) and ``s``
    such that the expected count is n; then exactly the n detections with the
    smallest ``u / p`` (u uniform) are taken, a Bernoulli(p) draw conditioned
    on its count.
    """
    weights = rng.gamma(0.5, 1.0, n_points) + 1e-9
    counts = np.bincount(point_rows, minlength=n_points)
    lo, hi = 0.0, _MAX_MISREAD / weights.min()
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        expected = (counts * np.minimum(_MAX_MISREAD, mid * weights)).sum()
        lo, hi = (mid, hi) if expected < n else (lo, mid)
    p = np.minimum(_MAX_MISREAD, hi * weights)
    key = rng.uniform(size=len(point_rows)) / p[point_rows]
    return np.sort(np.argsort(key, kind="stable")[:n])


def _wrong_ids(
    n: int,
    marker_ids: np.ndarray,
    corners: np.ndarray | None,
    target: KnownPoints,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Decode n of the (N,) true detections as another id of ``target``.

    Returns the (n,) chosen indices, their (n,) wrong ids and (n, 4, 2) corners
    [px] (None without ``corners``): the detection's own quad, its corner order
    turned as the wrong code matches (the detector orders corners by the decoded
    rotation).
    """
    if len(target.ids) < 2:
        raise CalibrationError("simulate: --false-kind wrong-id needs a carpet of >= 2 markers")
    if target.codes is None:
        raise CalibrationError("simulate: --false-kind wrong-id needs the target's codes")
    rows = target.index_of(marker_ids, missing_ok=True)
    candidates = np.flatnonzero(rows >= 0)
    n = min(n, len(candidates))
    confusable, turns = _confusable_ids(target.codes, rng)
    chosen = candidates[_misread(rows[candidates], len(target.ids), n, rng)]
    second = (rng.uniform(size=n) >= _PRIMARY_CONFUSION).astype(int)
    wrong = confusable[rows[chosen], second]
    if corners is None:
        return chosen, target.ids[wrong], None
    turn = turns[rows[chosen], second]
    roll = (np.arange(4) - turn[:, None]) % 4  # np.roll by `turn` along the corners
    turned = np.take_along_axis(corners[chosen], roll[:, :, None], axis=1)
    return chosen, target.ids[wrong], turned


def _ghosts(
    n: int,
    candidates: np.ndarray,
    frame_rows: np.ndarray,
    pixels: np.ndarray,
    corners: np.ndarray | None,
    n_frames: int,
    camera: CameraModel,
    noise_px: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """n duplicates of detections among ``candidates`` (indices into the (N,) true ones).

    A ghost image (a reflection in the camera's cover window) is displaced by
    about the same image vector in every frame: one session offset of 5..30 px
    in a random direction, scaled by 0.7..1.3 per frame, the quad rescaled by
    0.9..1.1 about its centre, fresh ``noise_px`` noise. A ghost that would
    leave the image is mirrored to the other side of its marker, then clipped.
    Returns (n,) source indices, (n, 2) pixels and (n, 4, 2) corners [px] (None
    without ``corners``).
    """
    source = rng.choice(candidates, n, replace=n > len(candidates))
    angle = rng.uniform(0.0, 2.0 * math.pi)
    length = math.exp(rng.uniform(math.log(_GHOST_PX[0]), math.log(_GHOST_PX[1])))
    per_frame = rng.uniform(0.7, 1.3, n_frames)
    direction = np.array([math.cos(angle), math.sin(angle)])
    shift = length * per_frame[frame_rows[source], None] * direction
    centre = pixels[source] + shift
    size = np.array([camera.width - 1.0, camera.height - 1.0])
    outside = ((centre < 0.0) | (centre > size)).any(axis=1)
    centre[outside] = pixels[source][outside] - shift[outside]
    if corners is None:
        centre = centre + rng.normal(0.0, noise_px, centre.shape)
        return source, np.clip(centre, 0.0, size), None
    scale = rng.uniform(0.9, 1.1, (n, 1, 1))
    quad = centre[:, None, :] + scale * (corners[source] - pixels[source][:, None, :])
    centre = centre + rng.normal(0.0, noise_px, centre.shape)
    quad = quad + rng.normal(0.0, noise_px, quad.shape)
    return source, np.clip(centre, 0.0, size), np.clip(quad, 0.0, size)
