"""walkcap's own attributes: WalkcapShotAPI on /Shot and WalkcapGaitAPI on /Shot/Walker."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from pxr import Gf, Usd, Vt

from pipeline.usd import prims
from schemas.usd import GAIT_API, SHOT_API

FIT_STAGES = ("preprocess", "recognize", "track", "texture")


def author_shot_info(
    stage: Usd.Stage, width: int, height: int, fps: float, frame_count: int, source: str, source_digest: str = ""
) -> None:
    shot = stage.OverridePrim(prims.SHOT)
    shot.ApplyAPI(SHOT_API)
    shot.GetAttribute("walkcap:shot:resolution").Set(Gf.Vec2i(int(width), int(height)))
    shot.GetAttribute("walkcap:shot:fps").Set(float(fps))
    shot.GetAttribute("walkcap:shot:frameCount").Set(int(frame_count))
    shot.GetAttribute("walkcap:shot:source").Set(str(source))
    shot.GetAttribute("walkcap:shot:sourceDigest").Set(str(source_digest))


def read_resolution(stage: Usd.Stage) -> tuple[int, int] | None:
    """The video raster authored on /Shot, or None when the stage has none."""
    shot = stage.GetPrimAtPath(prims.SHOT)
    if not shot:
        return None
    attr = shot.GetAttribute("walkcap:shot:resolution")
    if not attr or not attr.HasAuthoredValue():
        return None
    value = attr.Get()
    try:
        w, h = value
    except (TypeError, ValueError):  # not an int2 (a damaged or hand-edited stage)
        return None
    if not all(isinstance(x, int) and not isinstance(x, bool) for x in (w, h)):
        return None
    return (int(w), int(h)) if w > 0 and h > 0 else None


def author_gait(
    stage: Usd.Stage,
    *,
    period_frames: float | None = None,
    phase: float | None = None,
    pose: np.ndarray | None = None,
    start_frame: int = 0,
    direction: str | None = None,
    height_m: float | None = None,
    anchors: Sequence[int] | None = None,
    complement_anchors: Sequence[int] | None = None,
    fit: Mapping[str, float] | None = None,
    fully_visible: np.ndarray | None = None,
    light_gain: np.ndarray | None = None,
) -> None:
    """Author the gait attributes given (others are left as they are) on /Shot/Walker.
    `light_gain` (T, 3) replaces the layer's light samples (walkcap:walker:lightGain)."""
    walker = stage.OverridePrim(prims.WALKER)
    walker.ApplyAPI(GAIT_API)

    def attr(name: str) -> Usd.Attribute:
        return walker.GetAttribute(name)

    if period_frames is not None:
        attr("walkcap:gait:periodFrames").Set(float(period_frames))
    if phase is not None:
        attr("walkcap:gait:phase").Set(float(phase) % 1.0)
    if pose is not None:
        a = attr("walkcap:gait:pose")
        for k, p in enumerate(np.asarray(pose, dtype=np.float64)):
            a.Set(float(p) % 1.0, Usd.TimeCode(start_frame + k))
    if fully_visible is not None:
        a = attr("walkcap:walker:fullyVisible")
        for k, v in enumerate(np.asarray(fully_visible, dtype=bool)):
            a.Set(bool(v), Usd.TimeCode(start_frame + k))
    if light_gain is not None:
        a = attr("walkcap:walker:lightGain")
        a.Clear()
        for k, g in enumerate(np.round(np.asarray(light_gain, dtype=np.float64), 4)):
            a.Set(Gf.Vec3f(*map(float, g)), Usd.TimeCode(start_frame + k))
    if direction is not None:
        if direction not in ("left", "right", "unknown"):
            raise ValueError(f"direction {direction!r}; valid: left, right, unknown")
        attr("walkcap:gait:direction").Set(direction)
    if height_m is not None:
        attr("walkcap:walker:heightM").Set(float(height_m))
    if anchors is not None:
        attr("walkcap:gait:anchorFrames").Set(Vt.IntArray([int(a) for a in anchors]))
    if complement_anchors is not None:
        attr("walkcap:gait:complementAnchorFrames").Set(Vt.IntArray([int(a) for a in complement_anchors]))
    for name, value in (fit or {}).items():
        if name not in FIT_STAGES:
            raise ValueError(f"fit stage {name!r}; valid: {', '.join(FIT_STAGES)}")
        attr(f"walkcap:fit:{name}").Set(float(value))


def read_gait(stage: Usd.Stage, frames: range) -> dict:
    """The gait attributes of /Shot/Walker as plain values (pose sampled at `frames`)."""
    walker = stage.GetPrimAtPath(prims.WALKER)
    out: dict = {}
    if not walker or not walker.HasAPI(GAIT_API):
        return out
    get = lambda n: walker.GetAttribute(n).Get()  # noqa: E731
    out["period_frames"] = float(get("walkcap:gait:periodFrames") or 0.0)
    out["phase"] = float(get("walkcap:gait:phase") or 0.0)
    pose_attr = walker.GetAttribute("walkcap:gait:pose")
    out["pose"] = np.array([pose_attr.Get(Usd.TimeCode(k)) or 0.0 for k in frames], dtype=np.float64)
    vis_attr = walker.GetAttribute("walkcap:walker:fullyVisible")
    out["fully_visible"] = np.array([bool(vis_attr.Get(Usd.TimeCode(k))) for k in frames])
    gain_attr = walker.GetAttribute("walkcap:walker:lightGain")
    out["light_gain"] = np.array([tuple(gain_attr.Get(Usd.TimeCode(k)) or (1.0, 1.0, 1.0)) for k in frames],
                                 dtype=np.float64).reshape(len(frames), 3)
    out["direction"] = str(get("walkcap:gait:direction") or "unknown")
    out["height_m"] = float(get("walkcap:walker:heightM") or 0.0)
    out["anchors"] = [int(a) for a in (get("walkcap:gait:anchorFrames") or [])]
    out["complement_anchors"] = [int(a) for a in (get("walkcap:gait:complementAnchorFrames") or [])]
    out["fit"] = {s: float(get(f"walkcap:fit:{s}") or 0.0) for s in FIT_STAGES}
    return out


__all__ = ["author_gait", "author_shot_info", "read_gait", "read_resolution", "FIT_STAGES"]
