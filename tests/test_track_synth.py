"""The track stage on synthetic shots (issue 5), slow tier: joint error against recognition alone.

Each case is one of the recognize acceptance shots (tests/test_recognize_synth: a `walkcap
synth` video with its truth stage and the truth silhouettes as masks). Recognize runs over the
truth layers, then track over recognize; both composed stages are compared with the truth,
joint positions projected to pixels through each stage's own camera. The BVH walks are not the
prior's (another subject, speed and arm swing), so recognition alone is off by the difference
between that walker's posture and the prior's; tracking must recover most of it.

Set WALKCAP_TEST_SHOT_CACHE to a directory to keep the shots between sessions.
"""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd

from tests.test_recognize_synth import CASES, FRAMES, case_name, make_shot, run_stage

pytestmark = pytest.mark.slow

BVH_CASES = [c for c in CASES if c[0] == "bvh"]

SEGMENTS = {
    "thigh": (("l_thigh", "l_shank"), ("r_thigh", "r_shank")),
    "shank": (("l_shank", "l_foot"), ("r_shank", "r_foot")),
    "upper_arm": (("l_upper_arm", "l_forearm"), ("r_upper_arm", "r_forearm")),
}


def run_track(shot):
    """Run track over recognize over the truth layers; returns (outcome, composed stage)."""
    from pipeline.frames import FrameSource
    from pipeline.progress import FrameProgress
    from pipeline.runner import StageContext, _stage_over
    from pipeline.usd.stage import save_layer
    from stages.track import SPEC
    from stages.track.config import TrackConfig

    source = FrameSource.open(shot / "video.mp4", shot / "cache")
    stage, layer = _stage_over(shot, ["recognize", "truth", "model"], "track", source.fps, source.frame_count)
    ctx = StageContext("track", source, shot, stage, layer, TrackConfig(), None,
                       lambda label: FrameProgress(label, enabled=False))
    outcome = SPEC.run(ctx)
    save_layer(layer, shot / "layers" / "track.usda")
    return outcome, stage


def projected_joints(stage) -> np.ndarray:
    """(T, 12, 2) joint pixels through the stage's own camera (full raster)."""
    from pipeline.usd.camera import read_camera
    from pipeline.usd.shot_info import read_resolution
    from pipeline.usd.walker import joint_world_positions

    w, h = read_resolution(stage)
    cam = read_camera(stage, w, h, range(FRAMES))
    pos = joint_world_positions(stage, range(FRAMES))
    return np.stack([cam.project(pos[k], k)[0] for k in range(FRAMES)])


END_SEGMENTS = {"forearm": ("l_forearm", "r_forearm"), "foot": ("l_foot", "r_foot")}
"""Parts with no joint beyond them (the hand and the toes): their segment runs from the joint to
the part's distal axis end (schemas.body PartSpec.end), carried by the joint's world transform."""


def projected_ends(stage) -> dict[str, np.ndarray]:
    """Per END_SEGMENTS part, (T, 2) in-image vectors from its joint to its distal end (full raster)."""
    from pxr import UsdGeom, UsdSkel

    from pipeline.usd import prims
    from pipeline.usd.camera import read_camera
    from pipeline.usd.shot_info import read_resolution
    from schemas.body import JOINT_INDEX, Body

    w, h = read_resolution(stage)
    cam = read_camera(stage, w, h, range(FRAMES))
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root(stage.GetPrimAtPath(prims.WALKER)), Usd.PrimDefaultPredicate)
    query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath(prims.SKELETON)))
    xf = UsdGeom.XformCache()
    names = [n for pair in END_SEGMENTS.values() for n in pair]
    out: dict[str, list[np.ndarray]] = {n: [] for n in names}
    for k in range(FRAMES):
        xf.SetTime(Usd.TimeCode(k))
        mats = [np.array(m).T for m in query.ComputeJointWorldTransforms(xf, False)]
        for n in names:
            j = JOINT_INDEX[n]
            ex, ey = Body().part(j).end  # the direction matters, not the walker's height
            ends = np.stack([mats[j][:3, 3], (mats[j] @ np.array([ex, ey, 0.0, 1.0]))[:3]])
            px = cam.project(ends, k)[0]
            out[n].append(px[1] - px[0])
    return {n: np.asarray(v) for n, v in out.items()}


def _angle_mae_deg(ours: np.ndarray, truth: np.ndarray) -> float:
    d = np.arctan2(ours[:, 1], ours[:, 0]) - np.arctan2(truth[:, 1], truth[:, 0])
    return float(np.degrees(np.mean(np.abs((d + np.pi) % (2 * np.pi) - np.pi))))


def end_errors(ours: dict[str, np.ndarray], truth: dict[str, np.ndarray]) -> dict:
    """Segment angle MAE (degrees) of the END_SEGMENTS parts, both sides pooled."""
    return {f"{g}_deg": float(np.mean([_angle_mae_deg(ours[n], truth[n]) for n in pair]))
            for g, pair in END_SEGMENTS.items()}


def errors(ours: np.ndarray, truth: np.ndarray) -> dict:
    """Median joint error (px and % of the projected hip-to-ankle length) and segment angle MAE."""
    from schemas.body import JOINT_INDEX as J

    leg = np.median(np.linalg.norm(truth[:, J["l_shank"]] - truth[:, J["l_thigh"]], axis=1)
                    + np.linalg.norm(truth[:, J["l_foot"]] - truth[:, J["l_shank"]], axis=1))
    e = np.linalg.norm(ours - truth, axis=2)
    out = {"median_px": float(np.median(e)), "median_leg_pct": float(np.median(e) / leg * 100), "mean_px": float(np.mean(e))}
    for name, pairs in SEGMENTS.items():
        diffs = []
        for a, b in pairs:
            va, vb = ours[:, J[b]] - ours[:, J[a]], truth[:, J[b]] - truth[:, J[a]]
            d = np.arctan2(va[:, 1], va[:, 0]) - np.arctan2(vb[:, 1], vb[:, 0])
            diffs.append(np.abs((d + np.pi) % (2 * np.pi) - np.pi))
        out[f"{name}_deg"] = float(np.degrees(np.mean(diffs)))
    return out


@pytest.mark.parametrize("case", BVH_CASES, ids=[case_name(c) for c in BVH_CASES])
def test_tracking_beats_recognition_on_bvh_walks(case, shot_root, shared_data):
    shot = make_shot(shot_root, case, shared_data / "mocap")
    _, recognized = run_stage(shot)
    outcome, tracked = run_track(shot)
    truth_stage = Usd.Stage.Open(str(shot / "truth.usda"))
    truth, truth_ends = projected_joints(truth_stage), projected_ends(truth_stage)
    before = errors(projected_joints(recognized), truth) | end_errors(projected_ends(recognized), truth_ends)
    after = errors(projected_joints(tracked), truth) | end_errors(projected_ends(tracked), truth_ends)
    print(f"\n{case_name(case)} recognize {before}\n{case_name(case)} track     {after}")
    # Joint error (every joint, every frame) at least 40 % lower than recognition's (the
    # issue's bar), by the mean and by the median (measured 43-48 % lower by the median, 49-61 % by the mean, at 12123dd); the median within
    # its 1.5 % of the leg with room; the leg angles clearly better and within 3°, the upper
    # arms within 3° (the issue allows 5°).
    assert after["mean_px"] < 0.6 * before["mean_px"]
    assert after["median_px"] < 0.6 * before["median_px"]
    assert after["median_leg_pct"] <= 1.2
    assert after["thigh_deg"] < 0.6 * before["thigh_deg"]
    assert after["shank_deg"] < 0.6 * before["shank_deg"]
    assert after["thigh_deg"] <= 3.0 and after["shank_deg"] <= 3.0
    assert after["upper_arm_deg"] < 0.6 * before["upper_arm_deg"] and after["upper_arm_deg"] <= 3.0
    # Forearms and feet: the issue allows 5° (measured 1.9-2.3° and 2.7-3.5° at 12123dd; recognition 7-11°).
    assert after["forearm_deg"] <= 5.0 and after["forearm_deg"] < 0.6 * before["forearm_deg"]
    assert after["foot_deg"] <= 5.0 and after["foot_deg"] < 0.6 * before["foot_deg"]
    # The truth walker has the body model's widths: the measured ones stay near 1.
    from stages.track.shape import WIDTH_GROUPS

    widths = {g: outcome.quality[f"width_scale_{g}"] for g in WIDTH_GROUPS}
    assert all(0.85 <= v <= 1.15 for v in widths.values()), widths
    # The silhouette agrees with the truth masks better than recognition's did.
    assert outcome.quality["iou_median"] > outcome.quality["iou_before_median"]
    assert outcome.quality["iou_median"] > 0.85
    assert len(outcome.per_frame["residual_px"]) == FRAMES


def test_track_layer_meets_the_contract(shot_root):
    """Over recognize over the truth (a prior walk), the track layer keeps the joints where they
    were (recognition is exact there), authors anchors and validates as a capture's layer."""
    from pxr import Sdf

    from pipeline.usd.shot_info import read_gait
    from pipeline.usd.stage import set_root_metadata
    from pipeline.validate import failing, validate_stage

    shot = make_shot(shot_root, CASES[0], None)
    run_stage(shot)
    _, tracked = run_track(shot)
    truth_stage = Usd.Stage.Open(str(shot / "truth.usda"))
    err = errors(projected_joints(tracked), projected_joints(truth_stage))
    assert err["median_leg_pct"] < 1.5
    got = read_gait(tracked, range(FRAMES))
    truth = read_gait(truth_stage, range(FRAMES))
    assert got["fit"]["track"] > 0.85
    for key in ("anchors", "complement_anchors"):
        assert got[key]
        if len(got[key]) == len(truth[key]):
            assert max(abs(a - b) for a, b in zip(got[key], truth[key])) <= 2
    walker = tracked.GetPrimAtPath("/Shot/Walker")
    assert walker.GetAttribute("walkcap:track:residualPx").GetNumTimeSamples() == FRAMES
    (shot / "tracked.usda").unlink(missing_ok=True)
    root = Sdf.Layer.CreateNew(str(shot / "tracked.usda"))
    set_root_metadata(root, 30.0, FRAMES)
    root.subLayerPaths = ["./layers/track.usda", "./layers/recognize.usda", "./layers/truth.usda", "./layers/model.usda"]
    root.Save()
    findings = failing(validate_stage(shot / "tracked.usda"))
    assert findings == [], "\n".join(str(f) for f in findings)
