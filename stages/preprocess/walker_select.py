"""Walker selection: link mover blobs into tracks and choose THE walker by how it moves (§IV).

Cheng & Moura assume the walker is the mover; real shots hold others (a man doing jumping jacks
and a flip on a box in the Sports2D clip, pedestrians in vtest). The walker is chosen by
walking-like motion, never by size:

Linking (`MoverTracker.update`, one frame at a time). Each blob's centroid is mapped into the
reference frame (frame 0) by CameraMotion.to_reference[k], so a panning or zooming camera does
not move the tracks; a track predicts its reference position with a constant velocity fitted
to its last observations, and blobs are assigned to tracks by a Hungarian assignment on the
distance to the prediction (in track heights) plus a size-change penalty, within a gate. An
unassigned blob is a fragment of a track (a silhouette split by a low-contrast stretch: grey
trousers over a grey wall) and is merged into its observation when it lies mostly inside the
track's predicted box while the track's blob is smaller than usual, or when it is a smaller
piece stacked right above or below the track's blob that does not make it taller than it has
been; pieces stacked on each other also start one track together. A blob much larger than its
track's usual area that is also predicted to hold a second track, seen on its own just before,
is two movers touching: both tracks take it, each with its own predicted box cut to the blob
(`shared`). Tracks unseen for `max_gap_s` close. Before scoring, tracks that were only a piece
of another's silhouette (steady relative position, shorter) are folded into it
(`merge_fragment_tracks`).

Choosing (`select_walker`). Each track long enough gets a walking score in [0, 1], the product
of factors, each computed in reference coordinates from its fully visible observations (not
cut by the frame edge, not merged with another mover) with the walker's height taken as the
75th percentile of its box heights (a dropped-out part shortens a box, never lengthens it):
- travel: distance covered along x, in heights (≥ `min_travel_heights` earns full credit);
- speed: |v| in heights per second within the walking range (0.2–1.6 h/s);
- linearity: RMS deviation of the centroid's x(t) from a straight line (steady speed), in
  heights;
- monotonic: the share of 1/3-second windows that advance in the track's direction;
- vertical steadiness: robust detrended spread of the head's (box top's) y, in heights (a jump
  or a flip fails; the head is the part of a walker that stays level);
- size steadiness: robust detrended spread of the height, relative (crouching, flipping fail);
- upright: the median box height/width (a car or a crawl is wide);
- duration: √(seen whole for / `full_duration_s`), capped at 1: among several walkers (vtest's
  pedestrians) the one the shot follows longest is the walker;
- periodic legs: the share of the lower-third width's power (detrended) in the step band
  1.2–3 Hz (two steps per gait cycle); this factor can take away `periodic_weight` of the score.
A standing, jumping or flipping person scores near zero whatever its size. The best track is
the walker; other tracks that continue its straight line before or after it (an occlusion,
the walker leaving and re-entering a region) are stitched to it.

Per frame the walker is `present` when an observation exists and `fully_visible` when it also
does not touch the frame border; frames without one are NaN in bbox/centroid, never guessed.
`walker_mask` gives the walker's own silhouette in a frame: the connected regions of that
frame's blobs that belong to its observation, cut to its box where it shares a region with
another mover.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from stages.preprocess.pixels import apply_homography
from stages.preprocess.types import Blob, CameraMotion, WalkerTrack
from stages.preprocess.walker_config import WalkerSelectConfig

_INVALID = 1e6


@dataclass
class Observation:
    """A track's record of one frame (frame pixels unless named ref_)."""

    frame: int
    bbox: np.ndarray
    """(4,) float64 (x0, y0, x1, y1) frame pixels."""
    centroid: np.ndarray
    """(2,) float64, frame pixels."""
    ref_centroid: np.ndarray
    """(2,) float64, the centroid in reference-frame pixels."""
    ref_height: float
    """Height of the box measured in the reference frame (px)."""
    ref_top: float
    """y of the box's top centre in the reference frame (the head: the steadiest point of a
    walker, and the one a jump or a flip moves most)."""
    ref_scale: float
    """Reference pixels per frame pixel at the centroid (1 for a static camera)."""
    area: float
    lower_width: float
    """Width of the lowest third of the silhouette, frame px (NaN when unknown)."""
    touches_edge: bool
    shared: bool = False
    """The region also holds another mover: bbox and centroid are this track's prediction."""
    blob_count: int = 1


@dataclass
class Track:
    """A chain of observations of one mover."""

    id: int
    observations: list[Observation] = field(default_factory=list)
    _memo: dict = field(default_factory=dict, repr=False, compare=False)
    """Summaries of the recent observations, valid while the last one is the same object: the
    tracker asks for them several times per candidate per frame."""

    @property
    def last(self) -> Observation:
        return self.observations[-1]

    @property
    def frames(self) -> np.ndarray:
        return np.array([o.frame for o in self.observations], dtype=np.int64)

    def _memoised(self, key: tuple, compute):
        stamp = (len(self.observations), id(self.observations[-1]) if self.observations else None)
        if self._memo.get("stamp") != stamp:
            self._memo = {"stamp": stamp}
        if key not in self._memo:
            self._memo[key] = compute()
        return self._memo[key]

    def typical(self, attr: str, count: int = 10) -> float:
        def compute() -> float:
            values = [getattr(o, attr) for o in self.observations[-count:] if not o.shared]
            if not values:
                values = [getattr(o, attr) for o in self.observations[-count:]]
            return _median(values)

        return self._memoised(("typical", attr, count), compute)

    def tall_height(self, count: int = 30) -> float:
        """A high quantile of the recent reference heights: the track's whole height even when
        a low-contrast part of it was missing from most observations."""
        def compute() -> float:
            values = [o.ref_height for o in self.observations[-count:] if not o.shared] or [self.last.ref_height]
            return float(np.percentile(values, 90))

        return self._memoised(("tall", count), compute)

    def predict_ref(self, frame: int, window: int) -> np.ndarray:
        """Reference-frame centroid predicted at `frame` (constant velocity over `window` obs)."""
        slope, last_frame, last_ref = self._memoised(("velocity", window), lambda: self._velocity(window))
        if slope is None:
            return last_ref.copy()
        return last_ref + slope * (frame - last_frame)

    def _velocity(self, window: int) -> tuple[np.ndarray | None, float, np.ndarray]:
        """(slope per frame or None, the fit's last frame, its position there) over `window` obs."""
        obs = [o for o in self.observations[-window:] if not o.shared] or self.observations[-window:]
        if len(obs) < 2:
            return None, float(obs[-1].frame), obs[-1].ref_centroid.copy()
        t = np.array([o.frame for o in obs], dtype=np.float64)
        p = np.stack([o.ref_centroid for o in obs])
        if t[-1] - t[0] < 1:
            return None, float(t[-1]), p[-1].copy()
        a = np.polyfit(t - t[-1], p, 1)  # (2, 2): slope row, intercept row
        return a[0], float(t[-1]), a[1]


def _bbox_points(bbox: Sequence[float]) -> tuple[tuple[float, float], tuple[float, float]]:
    """The top and bottom centres of a box (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = (float(v) for v in bbox)
    cx = 0.5 * (x0 + x1)
    return (cx, y0), (cx, y1)


def _map_points(h: np.ndarray, points: Iterable[Sequence[float]]) -> list[tuple[float, float]]:
    """A few (x, y) points mapped by a 3×3 homography, on Python floats."""
    (a, b, c), (d, e, f), (g, k, m) = h.tolist()
    out = []
    for x, y in points:
        x, y = float(x), float(y)
        w = g * x + k * y + m
        w = w if w != 0.0 else 1e-300  # on the horizon: far away, not a ZeroDivisionError
        out.append(((a * x + b * y + c) / w, (d * x + e * y + f) / w))
    return out


def _median(values: Sequence[float]) -> float:
    """np.median of a few floats, exactly (the mean of the middle two of an even count)."""
    v = sorted(float(x) for x in values)
    n = len(v)
    return v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2


def _overlap_fraction(inner: Sequence[float], outer: Sequence[float]) -> float:
    """Fraction of box `inner`'s area inside box `outer`."""
    w = min(inner[2], outer[2]) - max(inner[0], outer[0])
    h = min(inner[3], outer[3]) - max(inner[1], outer[1])
    area = max((inner[2] - inner[0]) * (inner[3] - inner[1]), 1e-9)
    return max(w, 0.0) * max(h, 0.0) / area


class MoverTracker:
    """Links each frame's blobs into tracks (streaming; bounded per-frame records).

    Usage: `update(k, blobs_k, motion.to_reference[k])` for k = 0, 1, …, then
    `select_walker(tracker.tracks, T, fps)` or `tracker.select(T, fps)`.
    """

    def __init__(self, fps: float, config: WalkerSelectConfig = WalkerSelectConfig()):
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.fps = float(fps)
        self.config = config
        self.tracks: list[Track] = []
        self._active: list[Track] = []
        self._last_frame = -1

    def _observe(self, blob: Blob, to_ref: np.ndarray) -> Observation:
        bbox = np.asarray(blob.bbox, dtype=np.float64)
        centroid = np.asarray(blob.centroid, dtype=np.float64)
        top, bottom, ref_centroid = _map_points(to_ref, (*_bbox_points(blob.bbox), blob.centroid))
        ref_height = math.hypot(bottom[0] - top[0], bottom[1] - top[1])
        height = max(float(bbox[3] - bbox[1]), 1e-9)
        return Observation(
            frame=int(blob.frame), bbox=bbox, centroid=centroid,
            ref_centroid=np.array(ref_centroid), ref_height=ref_height,
            ref_top=top[1], ref_scale=ref_height / height, area=float(blob.area),
            lower_width=float(getattr(blob, "lower_width", np.nan)),
            touches_edge=bool(blob.touches_edge),
        )

    def update(self, frame: int, blobs: Sequence[Blob], to_reference: np.ndarray | None = None) -> None:
        """Add frame `frame`'s blobs (from `movers.blobs`), frames in increasing order.

        Args:
            frame: k.
            blobs: the frame's blobs (any Blob; `lower_width` is used when present).
            to_reference: (3, 3) homography frame k → reference (None: identity, static camera).
        """
        if frame <= self._last_frame:
            raise ValueError(f"frames must come in increasing order: got {frame} after {self._last_frame}")
        self._last_frame = frame
        cfg = self.config
        h_ref = np.eye(3) if to_reference is None else np.asarray(to_reference, dtype=np.float64)
        h_inv = np.linalg.inv(h_ref)
        obs = [self._observe(b, h_ref) for b in blobs]
        max_gap = max(1, round(cfg.max_gap_s * self.fps))
        self._active = [t for t in self._active if frame - t.last.frame <= max_gap]
        tracks = self._active

        # Predictions, in reference coordinates and as frame boxes.
        # The per-candidate arithmetic is on Python floats: a frame has a few blobs and tracks,
        # where numpy's per-call overhead costs more than the arithmetic, and this runs on the
        # thread that hands the mask workers their frames.
        preds, boxes, box_floats = [], [], []
        for t in tracks:
            p_ref = t.predict_ref(frame, cfg.velocity_window)
            ((px, py),) = _map_points(h_inv, (p_ref,))
            # Reference pixels per frame pixel there, down one pixel.
            (qx, qy), (rx, ry) = _map_points(h_ref, ((px, py), (px, py + 1.0)))
            last = t.last
            scale = last.ref_scale / max(math.hypot(rx - qx, ry - qy), 1e-9)
            x0, y0, x1, y1 = (float(v) for v in last.bbox)
            cx, cy = float(last.centroid[0]), float(last.centroid[1])
            # The centroid's offset within the last box, scaled to the predicted view.
            ox, oy = (cx - 0.5 * (x0 + x1)) * scale, (cy - 0.5 * (y0 + y1)) * scale
            hx, hy = 0.5 * (x1 - x0) * scale, 0.5 * (y1 - y0) * scale
            preds.append(p_ref)
            box_floats.append((px - ox - hx, py - oy - hy, px - ox + hx, py - oy + hy))
            boxes.append(np.array(box_floats[-1]))

        assigned: dict[int, list[int]] = {}
        used = set()
        if tracks and obs:
            cost = np.full((len(tracks), len(obs)), _INVALID)
            obs_ref = [(float(o.ref_centroid[0]), float(o.ref_centroid[1])) for o in obs]
            obs_box = [tuple(float(v) for v in o.bbox) for o in obs]
            max_size = math.log(2.5)
            for i, t in enumerate(tracks):
                h_t = max(t.typical("ref_height"), 1e-9)
                pred_x, pred_y = float(preds[i][0]), float(preds[i][1])
                young = 0.15 if len(t.observations) < 5 else 0.0
                for j, o in enumerate(obs):
                    d = math.hypot(obs_ref[j][0] - pred_x, obs_ref[j][1] - pred_y) / h_t
                    size = abs(math.log(max(o.ref_height, 1e-9) / h_t))
                    if d <= cfg.gate_heights or _overlap_fraction(obs_box[j], box_floats[i]) > 0.5 and size < max_size:
                        # A young track yields to an established one on a near tie.
                        cost[i, j] = d + 0.5 * size + young
            # Imported here, not at the top: stages.preprocess.core imports scipy.optimize
            # (0.3-0.8 s) beside the registration instead of on the stage's clock.
            from scipy.optimize import linear_sum_assignment

            rows, cols = linear_sum_assignment(cost)
            for i, j in zip(rows, cols):
                if cost[i, j] < _INVALID:
                    assigned[i] = [j]
                    used.add(j)
            # Fragments: unassigned blobs lying mostly inside an assigned track's predicted box,
            # or smaller blobs stacked right above or below its blob (legs split from a torso).
            for j, o in enumerate(obs):
                if j in used:
                    continue
                best, best_f = None, cfg.fragment_overlap
                for i, js in assigned.items():
                    main = obs[js[0]]
                    if o.area <= 0.5 * main.area and _stacked(o.bbox, main.bbox, cfg.stack_gap):
                        # …but not a piece that would make the track taller than it has been
                        # (someone else's feet just above the walker's head).
                        joint = (max(o.bbox[3], main.bbox[3]) - min(o.bbox[1], main.bbox[1])) * main.ref_scale
                        f = 1.0 if joint <= 1.15 * tracks[i].tall_height() else 0.0
                    elif sum(obs[j2].area for j2 in js) >= 0.85 * tracks[i].typical("area"):
                        continue  # the track is whole already: a blob in its box is someone else
                    else:
                        f = _overlap_fraction(o.bbox, _grow(boxes[i], 0.15))
                    if f >= best_f:
                        best, best_f = i, f
                if best is not None:
                    assigned[best].append(j)
                    used.add(j)

        shared_with: dict[int, int] = {}
        # Two movers in one region: an unassigned track predicted inside a big assigned blob.
        for i, t in enumerate(tracks):
            if i in assigned or len(t.observations) < 5:
                continue
            # Only a track seen on its own just before (not one coasting on predictions) can
            # be hidden inside another's region; and not for longer than a track may be lost.
            own = [o for o in t.observations if not o.shared]
            if not own or frame - own[-1].frame > max_gap or len(own) < 5:
                continue
            for i2, js in assigned.items():
                j = js[0]
                # The region must be larger than its own track usually is, by about the
                # hidden track's size: a fragment rejoining its body does not make it so.
                a_own, a_hidden = tracks[i2].typical("area"), t.typical("area")
                if (_overlap_fraction(boxes[i], obs[j].bbox) >= 0.6
                        and obs[j].area >= max(cfg.merge_area_ratio * a_own, 0.8 * (a_own + a_hidden))):
                    shared_with[i] = j
                    break

        for i, js in assigned.items():
            t = tracks[i]
            o = _merge([obs[j] for j in js])
            if any(shared_with.get(i2) == js[0] for i2 in shared_with):
                o = _shared(o, boxes[i], preds[i], h_inv)
            t.observations.append(o)
        for i, j in shared_with.items():
            tracks[i].observations.append(_shared(obs[j], boxes[i], preds[i], h_inv))
        # New tracks; pieces of one new silhouette, stacked one above the other, start one track.
        fresh = [j for j in range(len(obs)) if j not in used]
        groups: list[list[int]] = []
        for j in fresh:
            for g in groups:
                if any(_stacked(obs[j].bbox, obs[g0].bbox, cfg.stack_gap) for g0 in g):
                    g.append(j)
                    break
            else:
                groups.append([j])
        for g in groups:
            t = Track(len(self.tracks), [_merge([obs[j] for j in g])])
            self.tracks.append(t)
            self._active.append(t)

    def select(self, frame_count: int) -> WalkerTrack:
        """`select_walker` over this tracker's tracks."""
        return select_walker(self.tracks, frame_count, self.fps, self.config)


def _stacked(a: np.ndarray, b: np.ndarray, gap_fraction: float) -> bool:
    """Boxes one above the other: overlapping over half the narrower's width, with a vertical
    gap of at most `gap_fraction` of their joint height."""
    narrow = min(a[2] - a[0], b[2] - b[0])
    overlap = min(a[2], b[2]) - max(a[0], b[0])
    gap = max(a[1], b[1]) - min(a[3], b[3])
    joint = max(a[3], b[3]) - min(a[1], b[1])
    return overlap >= 0.5 * narrow and gap <= gap_fraction * joint


def _grow(box: np.ndarray, fraction: float) -> np.ndarray:
    half = 0.5 * (box[2:] - box[:2]) * (1.0 + fraction)
    c = 0.5 * (box[:2] + box[2:])
    return np.concatenate([c - half, c + half])


def _merge(parts: list[Observation]) -> Observation:
    """One observation from a track's main blob and its fragments."""
    if len(parts) == 1:
        return parts[0]
    areas = np.array([p.area for p in parts])
    bbox = np.concatenate([np.min([p.bbox[:2] for p in parts], axis=0), np.max([p.bbox[2:] for p in parts], axis=0)])
    centroid = np.average([p.centroid for p in parts], axis=0, weights=areas)
    ref_centroid = np.average([p.ref_centroid for p in parts], axis=0, weights=areas)
    scale = float(np.average([p.ref_scale for p in parts], weights=areas))
    lowest = max(parts, key=lambda p: p.bbox[3])
    return Observation(
        frame=parts[0].frame, bbox=bbox, centroid=centroid, ref_centroid=ref_centroid,
        ref_height=float((bbox[3] - bbox[1]) * scale), ref_top=min(p.ref_top for p in parts),
        ref_scale=scale, area=float(areas.sum()),
        lower_width=lowest.lower_width, touches_edge=any(p.touches_edge for p in parts),
        shared=any(p.shared for p in parts), blob_count=sum(p.blob_count for p in parts),
    )


def _shared(o: Observation, predicted_box: np.ndarray, pred_ref: np.ndarray, h_inv: np.ndarray) -> Observation:
    """A track's observation in a region it shares with another mover: its own predicted box
    (cut to the region) and predicted centroid."""
    box = np.concatenate([np.maximum(predicted_box[:2], o.bbox[:2]), np.minimum(predicted_box[2:], o.bbox[2:])])
    if np.any(box[2:] <= box[:2]):
        box = predicted_box.copy()
    return Observation(
        frame=o.frame, bbox=box, centroid=apply_homography(h_inv, pred_ref), ref_centroid=pred_ref.copy(),
        ref_height=float((box[3] - box[1]) * o.ref_scale), ref_top=o.ref_top, ref_scale=o.ref_scale,
        area=o.area * float((box[2] - box[0]) * (box[3] - box[1])) / max(float(np.prod(o.bbox[2:] - o.bbox[:2])), 1e-9),
        lower_width=np.nan, touches_edge=o.touches_edge, shared=True,
    )


# -- walking score --------------------------------------------------------------------------


@dataclass(frozen=True)
class WalkingEvidence:
    """The factors of one track's walking score (all in [0, 1] except the raw measures)."""

    score: float
    travel_heights: float
    speed_hps: float
    """Signed speed along reference x, heights per second."""
    linearity_rms: float
    monotonic: float
    vertical_rms: float
    size_rms: float
    step_power: float
    """Share of the lower-width oscillation's power in the step band."""
    step_hz: float
    """Frequency of the strongest lower-width oscillation (Hz), NaN when too short."""
    factors: dict = field(default_factory=dict)


def _detrended_rms(t: np.ndarray, v: np.ndarray) -> float:
    if len(v) < 3:
        return 0.0
    fit = np.polyval(np.polyfit(t, v, 1), t)
    return float(np.sqrt(np.mean((v - fit) ** 2)))


def _detrended_spread(t: np.ndarray, v: np.ndarray) -> float:
    """Robust spread (1.4826 · MAD) about a straight-line trend: frames where a low-contrast
    part of the silhouette dropped out are outliers, not spread."""
    if len(v) < 3:
        return 0.0
    r = v - np.polyval(np.polyfit(t, v, 1), t)
    keep = np.abs(r - np.median(r)) <= 3.0 * 1.4826 * np.median(np.abs(r - np.median(r))) + 1e-9
    if keep.sum() >= 3:
        r = v - np.polyval(np.polyfit(t[keep], v[keep], 1), t)
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def _step_power(frames: np.ndarray, values: np.ndarray, fps: float, band: tuple[float, float]) -> tuple[float, float]:
    """(share of power in `band`, peak frequency) of a detrended, evenly resampled signal."""
    ok = np.isfinite(values)
    frames, values = frames[ok], values[ok]
    if len(frames) < 8:
        return float("nan"), float("nan")
    grid = np.arange(frames[0], frames[-1] + 1)
    v = np.interp(grid, frames, values)
    if len(grid) < max(8, int(0.8 * fps)):
        return float("nan"), float("nan")
    # Remove the slow trend (a moving average over one second: walking towards the camera,
    # occlusions), keep the step oscillation.
    win = max(3, round(fps) | 1)
    pad = np.pad(v, win // 2, mode="edge")
    trend = np.convolve(pad, np.ones(win) / win, mode="valid")
    x = (v - trend) * np.hanning(len(v))
    n = 1 << int(np.ceil(np.log2(len(x) * 4)))
    power = np.abs(np.fft.rfft(x, n)) ** 2
    freqs = np.fft.rfftfreq(n, 1.0 / fps)
    considered = (freqs >= 0.3) & (freqs <= min(6.0, 0.5 * fps))
    total = power[considered].sum()
    if total <= 0:
        return 0.0, float("nan")
    in_band = (freqs >= band[0]) & (freqs <= band[1])
    peak = freqs[considered][np.argmax(power[considered])]
    return float(power[in_band].sum() / total), float(peak)


def walking_evidence(track: Track, fps: float, config: WalkerSelectConfig = WalkerSelectConfig()) -> WalkingEvidence:
    """How walking-like a track moves (see the module docstring for each factor)."""
    cfg = config
    # The walker must be seen whole (not cut by the frame, not merged with another mover)
    # for at least min_track_s; only those observations are measured.
    obs = [o for o in track.observations if not o.touches_edge and not o.shared]
    frames = np.array([o.frame for o in obs], dtype=np.float64)
    zero = WalkingEvidence(0.0, 0.0, 0.0, np.inf, 0.0, np.inf, np.inf, 0.0, float("nan"))
    if len(obs) < 5 or (frames[-1] - frames[0] + 1) < cfg.min_track_s * fps:
        return zero
    t = frames / fps
    ref = np.stack([o.ref_centroid for o in obs])
    heights = np.array([o.ref_height for o in obs])
    # The walker's height: an upper quantile, since a low-contrast part may drop out of the
    # silhouette in some frames (it shortens the box, it never lengthens it).
    h = float(np.percentile(heights, 75))
    if h <= 0:
        return zero
    x = ref[:, 0]
    top = np.array([o.ref_top for o in obs])
    v = float(np.polyfit(t, x, 1)[0])
    duration = t[-1] - t[0]
    travel = abs(v) * duration / h
    speed = abs(v) / h
    lin = _detrended_rms(t, x) / h
    vert = _detrended_spread(t, top) / h
    size = _detrended_spread(t, heights) / h
    # Monotonic progression over windows of a third of a second.
    lag = max(1, round(fps / 3))
    grid = np.arange(frames[0], frames[-1] + 1)
    xg = np.interp(grid, frames, x)
    steps = xg[lag:] - xg[:-lag]
    mono = float(np.mean(np.sign(steps) == np.sign(v))) if steps.size and v != 0 else 0.0
    # Upright: a walking person's box is taller than wide (a car, a crawl or a flip is not).
    aspect = float(np.median([(o.bbox[3] - o.bbox[1]) / max(o.bbox[2] - o.bbox[0], 1e-9) for o in obs]))
    scale = np.array([o.ref_scale for o in obs])
    lower = np.array([o.lower_width for o in obs]) * scale / h
    power, peak = _step_power(frames, lower, fps, cfg.step_band_hz)

    lo, hi = cfg.speed_range_hps
    if speed <= 0:
        f_speed = 0.0
    elif speed < lo:
        f_speed = float(np.exp(-0.5 * (np.log(speed / lo) / 0.5) ** 2))
    elif speed > hi:
        f_speed = float(np.exp(-0.5 * (np.log(speed / hi) / 0.35) ** 2))
    else:
        f_speed = 1.0
    factors = {
        "travel": min(1.0, travel / cfg.min_travel_heights),
        "speed": f_speed,
        "linearity": float(np.exp(-((lin / cfg.linearity_tolerance) ** 2))),
        "monotonic": float(np.clip((mono - 0.5) / 0.4, 0.0, 1.0)),
        "vertical": float(np.exp(-((vert / cfg.vertical_tolerance) ** 2))),
        "size": float(np.exp(-((size / cfg.size_tolerance) ** 2))),
        "periodic": 0.5 if not np.isfinite(power) else float(np.clip(power / 0.5, 0.0, 1.0)),
        "duration": float(np.sqrt(min(1.0, duration / cfg.full_duration_s))),
        "upright": float(np.clip((aspect - cfg.upright_aspect[0]) / (cfg.upright_aspect[1] - cfg.upright_aspect[0]), 0.0, 1.0)),
    }
    score = 1.0
    for name, value in factors.items():
        score *= (1.0 - cfg.periodic_weight * (1.0 - value)) if name == "periodic" else value
    return WalkingEvidence(float(score), float(travel), float(np.sign(v) * speed), float(lin), mono,
                           float(vert), float(size), float(power), peak, factors)


def _co_moving_partial(small: Track, big: Track, cfg: WalkerSelectConfig) -> bool:
    """`small` is a piece of `big`'s silhouette (legs split from a torso): over the frames both
    were seen on their own, its box sits stacked on or inside big's, at a steady relative
    position, and it is clearly shorter."""
    by_frame = {o.frame: o for o in big.observations if not o.shared}
    pairs = [(o, by_frame[o.frame]) for o in small.observations if not o.shared and o.frame in by_frame]
    if len(pairs) < 3:
        return False
    h_small = np.median([a.ref_height for a, _ in pairs])
    h_big = np.median([b.ref_height for _, b in pairs])
    if h_small > 0.7 * h_big:
        return False
    adjacent = sum(_stacked(a.bbox, b.bbox, cfg.stack_gap) or _overlap_fraction(a.bbox, b.bbox) >= 0.5 for a, b in pairs)
    if adjacent < 0.7 * len(pairs):
        return False
    joint = h_small + h_big
    rel = np.array([a.ref_centroid - b.ref_centroid for a, b in pairs]) / joint
    t = np.array([a.frame for a, _ in pairs], dtype=np.float64)
    if t[-1] > t[0]:
        drift = np.abs(np.polyfit(t, rel, 1)[0]) * (t[-1] - t[0])
        if np.any(drift > 0.15):
            return False
    return bool(np.all(np.std(rel, axis=0) <= 0.1))


def merge_fragment_tracks(tracks: Sequence[Track], cfg: WalkerSelectConfig = WalkerSelectConfig()) -> list[Track]:
    """Tracks with the pieces of one silhouette folded into the track of its main piece.

    Linking frame by frame can leave a body's low-contrast part (the legs, say) as its own
    track alongside the torso's; `_co_moving_partial` recognises such a piece by its steady
    place on the main track over the frames they share, and its observations are merged into
    the main track's (per frame, `_merge`).
    """
    tracks = sorted(tracks, key=lambda t: -len(t.observations))
    absorbed: set[int] = set()
    out = []
    for big in tracks:
        if big.id in absorbed:
            continue
        merged = {o.frame: o for o in big.observations}
        lo, hi = big.observations[0].frame, big.observations[-1].frame
        for small in tracks:
            if small is big or small.id in absorbed or len(small.observations) < 3:
                continue
            if small.observations[-1].frame < lo or small.observations[0].frame > hi:
                continue
            if _co_moving_partial(small, big, cfg):
                absorbed.add(small.id)
                for o in small.observations:
                    mine = merged.get(o.frame)
                    merged[o.frame] = o if mine is None else _merge([mine, o])
        out.append(Track(big.id, [merged[k] for k in sorted(merged)]))
    return out


def _stitch(walker: Track, others: list[Track], fps: float, cfg: WalkerSelectConfig) -> tuple[list[Observation], int]:
    """The walker's observations joined with those of tracks on its straight line.

    A track is joined when its reference positions lie within `stitch_heights` of the walker's
    line x(k), y(k) and its height is comparable (a partly occluded walker is smaller, not
    larger); in frames where both have an observation, the other's box must overlap the
    walker's (pieces of one silhouette), and they are merged, otherwise the track is refused
    when such conflicts exceed a fifth of its frames.
    """
    obs = [o for o in walker.observations if not o.shared] or walker.observations
    frames = np.array([o.frame for o in obs], dtype=np.float64)
    ref = np.stack([o.ref_centroid for o in obs])
    h = float(np.median([o.ref_height for o in obs]))
    line = np.polyfit(frames, ref, 1) if len(obs) >= 2 else np.array([[0.0, 0.0], ref[0]])
    by_frame = {o.frame: o for o in walker.observations}
    joined = 0
    for t in sorted(others, key=lambda t: -len(t.observations)):
        heights = np.array([o.ref_height for o in t.observations])
        if not 0.4 <= np.median(heights) / h <= 1.3:
            continue
        tf = t.frames.astype(np.float64)
        pos = np.stack([o.ref_centroid for o in t.observations])
        err = np.hypot(pos[:, 0] - np.polyval(line[:, 0], tf), pos[:, 1] - np.polyval(line[:, 1], tf)) / h
        if np.median(err) > cfg.stitch_heights:
            continue
        overlap = [o for o in t.observations if o.frame in by_frame]
        conflicts = sum(_overlap_fraction(o.bbox, _grow(by_frame[o.frame].bbox, 0.1)) < 0.5 for o in overlap)
        if conflicts > 0.2 * len(t.observations):
            continue
        for o in t.observations:
            mine = by_frame.get(o.frame)
            if mine is None:
                by_frame[o.frame] = o
            elif _overlap_fraction(o.bbox, _grow(mine.bbox, 0.1)) >= 0.5 and not mine.shared:
                by_frame[o.frame] = _merge([mine, o])
        joined += 1
    return [by_frame[k] for k in sorted(by_frame)], joined


def select_walker(
    tracks: Sequence[Track],
    frame_count: int,
    fps: float,
    config: WalkerSelectConfig = WalkerSelectConfig(),
) -> WalkerTrack:
    """Choose the walker among the mover tracks by walking-like motion (not by size).

    Args:
        tracks: from `MoverTracker.tracks`.
        frame_count: T, frames of the processed range.
        fps: frame rate (frequencies and speeds are per second).
        config: scoring and stitching (`WalkerSelectConfig`).

    Returns:
        WalkerTrack over T frames. No walking track: present all False, direction 0,
        walking_score 0 and a note saying so.
    """
    cfg = config
    T = int(frame_count)
    tracks = merge_fragment_tracks(tracks, cfg)
    long_enough = [t for t in tracks if len(t.observations) >= max(5, int(cfg.min_track_s * fps))]
    evidence = {t.id: walking_evidence(t, fps, cfg) for t in long_enough}
    present = np.zeros(T, bool)
    bbox = np.full((T, 4), np.nan)
    centroid = np.full((T, 2), np.nan)
    if not evidence or max(e.score for e in evidence.values()) <= 0.0:
        return WalkerTrack(present, present.copy(), bbox, centroid, 0, 0.0, len(long_enough),
                           ("no mover moved like a walker",))
    best = max(long_enough, key=lambda t: evidence[t.id].score)
    ev = evidence[best.id]
    others = [t for t in tracks if t is not best]
    obs, joined = _stitch(best, others, fps, cfg)
    visible = np.zeros(T, bool)
    shared = 0
    for o in obs:
        if 0 <= o.frame < T:
            present[o.frame] = True
            visible[o.frame] = not o.touches_edge
            bbox[o.frame] = o.bbox
            centroid[o.frame] = o.centroid
            shared += o.shared
    notes = [(f"walking evidence: travel {ev.travel_heights:.2f} heights, speed {ev.speed_hps:+.2f} heights/s, "
              f"step band power {ev.step_power:.2f} (peak {ev.step_hz:.2f} Hz)")]
    if joined:
        notes.append(f"{joined} further track piece(s) on the walker's line were joined to it")
    if shared:
        notes.append(f"in {shared} frame(s) the walker shared a region with another mover (its box is predicted there)")
    distractors = sum(1 for t in long_enough if t is not best)
    return WalkerTrack(
        present=present, fully_visible=visible, bbox=bbox, centroid=centroid,
        direction=1 if ev.speed_hps >= 0 else -1, walking_score=float(ev.score),
        other_tracks=int(distractors), notes=tuple(notes),
    )


def track_walker(
    blobs_per_frame: Iterable[Sequence[Blob]],
    fps: float,
    motion: CameraMotion | None = None,
    config: WalkerSelectConfig = WalkerSelectConfig(),
    progress: Callable[[int, int], None] | None = None,
) -> WalkerTrack:
    """Link every frame's blobs and choose the walker (a convenience over `MoverTracker`).

    Args:
        blobs_per_frame: for k = 0, 1, …, the blobs of frame k (`movers.blobs`).
        fps: frame rate.
        motion: the camera motion (None: static camera).
        config: `WalkerSelectConfig`.
        progress: called as progress(done, total) per frame (total = motion's frame count or 0).
    """
    tracker = MoverTracker(fps, config)
    total = motion.frame_count if motion is not None else 0
    k = -1
    for k, frame_blobs in enumerate(blobs_per_frame):
        tracker.update(k, frame_blobs, None if motion is None else motion.to_reference[k])
        if progress is not None:
            progress(k + 1, total)
    return tracker.select(total if motion is not None else k + 1)


def mark_partial_views(track: WalkerTrack, fps: float, tolerance: float = 0.15, window_s: float = 1.0) -> WalkerTrack:
    """`track` with frames whose box is much shorter than the walker's height around them (the
    walker half hidden behind scenery: a tree, a parked car, the frame's own edge under a
    moving camera) no longer marked fully visible. The height is compared with the median over
    the present frames within ±`window_s` (a walker approaching the camera grows slowly);
    shorter by more than `tolerance` is a partial view."""
    heights = track.bbox[:, 3] - track.bbox[:, 1]
    heights = np.where(np.isfinite(heights), heights, 0.0)
    return _unmark_dips(track, heights, fps, tolerance, window_s, "box much shorter than around them")


def mark_shrunken_views(track: WalkerTrack, areas: np.ndarray, fps: float, tolerance: float = 0.35,
                        window_s: float = 1.0) -> WalkerTrack:
    """`track` with frames whose walker mask is much smaller than around them no longer marked
    fully visible: scenery in front of part of the walker that leaves the box's height alone
    (a tree trunk hiding her front leg and arm), or a frame whose mask mostly failed. A walking
    silhouette's area swings by about ±20 % over a cycle (on the Sports2D clip the smallest
    unoccluded frame has 0.72 of the local median), so a drop below 1 − `tolerance` of the
    median over the present frames within ±`window_s` is a partial view, not a gait phase.

    Args:
        track: the chosen walker.
        areas: (T,) pixels of the walker's own mask per frame (0 where absent).
        fps: frame rate.
    """
    return _unmark_dips(track, np.asarray(areas, dtype=np.float64), fps, tolerance, window_s,
                        "mask much smaller than around them")


def _unmark_dips(track: WalkerTrack, size: np.ndarray, fps: float, tolerance: float, window_s: float,
                 what: str) -> WalkerTrack:
    """`track` with the fully visible frames whose `size` (T,) (> 0 where measured) is below
    1 − `tolerance` of its median over the measured present frames within ±`window_s` marked
    partial views, and a note saying how many (`what` says why)."""
    import dataclasses

    present = np.flatnonzero(track.present & (size > 0))
    visible = track.fully_visible.copy()
    half = max(1, round(window_s * fps))
    for k in np.flatnonzero(visible):
        near = present[np.abs(present - k) <= half]
        if near.size and size[k] < (1.0 - tolerance) * np.median(size[near]):
            visible[k] = False
    hidden = int(track.fully_visible.sum() - visible.sum())
    if not hidden:
        return track
    notes = (*track.notes, f"{hidden} frame(s) show the walker partly hidden ({what})")
    return dataclasses.replace(track, fully_visible=visible, notes=notes)


def walking_direction(track: WalkerTrack) -> int:
    """+1 when the walker moves towards +x in the reference frame, -1 towards -x (0: none)."""
    return int(track.direction)


def walker_mask(mask: np.ndarray, blobs: Sequence[Blob], track: WalkerTrack, k: int) -> np.ndarray:
    """The walker's own silhouette in frame k.

    Args:
        mask: bool (H, W), the mover mask of frame k (`movers.mover_mask`).
        blobs: the blobs of that mask (`movers.blobs(mask, k)`).
        track: the chosen walker.
        k: frame index.

    Returns:
        bool (H, W): the pixels of the regions belonging to the walker's observation in frame
        k (its fragments merged); a region it shares with another mover is cut to the walker's
        own box; all False where the walker is absent.
    """
    mask = np.asarray(mask, dtype=bool)
    out = np.zeros(mask.shape, bool)
    if not (0 <= k < len(track.present)) or not track.present[k]:
        return out
    box = track.bbox[k]
    mine = []
    for b in blobs:
        bb = np.asarray(b.bbox, dtype=np.float64)
        cx, cy = b.centroid
        inside = box[0] - 1 <= cx <= box[2] + 1 and box[1] - 1 <= cy <= box[3] + 1
        # Mostly inside the walker's box, or filling a good part of it (a region it shares
        # with a touching mover, whose centroid lies outside).
        if inside or _overlap_fraction(bb, box) >= 0.5 or _overlap_fraction(box, bb) >= 0.3:
            mine.append(bb)
    if not mine:
        return out
    h, w = mask.shape
    x0 = int(min(b[0] for b in mine)); y0 = int(min(b[1] for b in mine))
    x1 = int(max(b[2] for b in mine)); y1 = int(max(b[3] for b in mine))
    crop = mask[y0:y1, x0:x1]
    n, labels, stats, _ = cv2.connectedComponentsWithStats(crop.view(np.uint8), connectivity=8)
    wanted = {tuple(int(v) for v in b) for b in mine}
    keep = np.zeros(n, bool)
    for i in range(1, n):
        x, y, bw, bh = (int(v) for v in stats[i, :4])
        keep[i] = (x0 + x, y0 + y, x0 + x + bw, y0 + y + bh) in wanted  # whole regions only
    out[y0:y1, x0:x1] = keep[labels]
    # A region that reaches well beyond the walker's box is shared with another mover: cut it.
    bx0, by0 = max(0, int(np.floor(box[0])) - 1), max(0, int(np.floor(box[1])) - 1)
    bx1, by1 = min(w, int(np.ceil(box[2])) + 1), min(h, int(np.ceil(box[3])) + 1)
    if x0 < bx0 or y0 < by0 or x1 > bx1 or y1 > by1:
        clip = np.zeros_like(out)
        clip[by0:by1, bx0:bx1] = True
        out &= clip
    return out
