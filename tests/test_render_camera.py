"""Camera bridge: a USD camera authored by author_camera, read back by the shot reader and
rendered by Mitsuba, puts things where CameraTrack.project says (DESIGN §4 projection, §5).

Small flat squares, parallel to the image plane of the shot's first frame, are rendered through
cameras with different focal lengths (zoom across frames), principal points away from the
image centre, rotated and translated poses, and two aspect ratios. Each square's rendered
centroid is compared with the area centroid of its four corners projected by CameraTrack.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.camera_model import CameraTrack, look_at, rotation_yaw_pitch_roll
from renders.render import render_frames
from tests.test_render_helpers import facing_square, fast_variants, new_stage, polygon_centroid, quad, save

# (width, height, cx, cy, focal lengths per frame (zoom), yaw/pitch/roll per frame)
CASES = {
    "centred": (160, 120, 80.0, 60.0, [150.0, 260.0], [(0.0, 0.0, 0.0), (0.03, -0.02, 0.0)]),
    "off_centre_rotated": (160, 120, 67.5, 71.25, [110.0, 190.0, 330.0],
                           [(0.2, -0.1, 0.15), (0.22, -0.08, 0.1), (0.25, -0.05, 0.05)]),
    "wide_16_9": (144, 81, 79.2, 36.4, [180.0, 240.0], [(-0.1, 0.05, -0.2), (-0.12, 0.06, -0.22)]),
}
MAX_ERROR_PX = 0.5


def _track(case) -> CameraTrack:
    w, h, cx, cy, focals, angles = case
    mats = []
    for k, (yaw, pitch, roll) in enumerate(angles):
        m = np.eye(4)
        m[:3, :3] = rotation_yaw_pitch_roll(yaw, pitch, roll)
        m[:3, 3] = [0.3 * k, 1.2 - 0.1 * k, 5.0 + 0.2 * k]
        mats.append(m)
    return CameraTrack(w, h, np.stack(mats), np.asarray(focals), cx, cy)


def _square_centres(track: CameraTrack) -> list[np.ndarray]:
    """World points seen near the principal point at frame 0, at several depths."""
    m = track.cam_to_world[0]
    f = track.focal_px[0]
    pixels = [(-12, -8, 4.0), (0, -9, 6.0), (12, -7, 5.0), (-11, 6, 7.5), (1, 7, 3.5), (13, 5, 8.0)]
    out = []
    for dx, dy, depth in pixels:
        # A pixel offset (dx, dy) from the principal point at `depth` metres, in the camera frame.
        p_cam = np.array([dx / f * depth, -dy / f * depth, -depth])
        out.append(m[:3, :3] @ p_cam + m[:3, 3])
    return out


def build_camera_stage(name: str, directory):
    """(track, stage path, square corners) of case `name`."""
    track = _track(CASES[name])
    stage, layer = new_stage(directory, track)
    squares = []
    for i, c in enumerate(_square_centres(track)):
        depth = float(np.linalg.norm(c - track.cam_to_world[0][:3, 3]))
        half = 2.2 * depth / track.focal_px[0]  # about 4.4 px across at frame 0
        corners = facing_square(c, track.cam_to_world[0], half)
        quad(stage, f"/Shot/Squares/sq{i}", corners)
        squares.append(corners)
    return track, save(stage, layer), squares


@pytest.fixture(scope="module", params=sorted(CASES))
def camera_stage(request, tmp_path_factory):
    return (request.param, *build_camera_stage(request.param, tmp_path_factory.mktemp(request.param)))


def _measure(track: CameraTrack, image: np.ndarray, squares, frame: int) -> list[float]:
    """Centroid errors (px) of the squares fully inside the image and apart from each other."""
    lum = image[:, :, 0].astype(np.float64)
    predicted = [track.project(c, frame)[0] for c in squares]
    boxes = [(p.min(0), p.max(0)) for p in predicted]
    errors, covered = [], np.zeros(lum.shape, bool)
    for i, (quad_px, (lo, hi)) in enumerate(zip(predicted, boxes)):
        inside = lo[0] > 3 and lo[1] > 3 and hi[0] < track.width - 3 and hi[1] < track.height - 3
        apart = all(
            j == i or (hi[0] + 3 < lo2[0] or hi2[0] + 3 < lo[0] or hi[1] + 3 < lo2[1] or hi2[1] + 3 < lo[1])
            for j, (lo2, hi2) in enumerate(boxes)
        )
        x0, y0 = int(np.floor(lo[0])) - 2, int(np.floor(lo[1])) - 2
        x1, y1 = int(np.ceil(hi[0])) + 2, int(np.ceil(hi[1])) + 2
        covered[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)] = True
        if not (inside and apart):
            continue
        window = np.zeros_like(lum)
        window[y0:y1, x0:x1] = lum[y0:y1, x0:x1]
        ys, xs = np.mgrid[0:lum.shape[0], 0:lum.shape[1]]
        total = window.sum()
        got = np.array([((xs + 0.5) * window).sum() / total, ((ys + 0.5) * window).sum() / total])
        errors.append(float(np.linalg.norm(got - polygon_centroid(quad_px))))
    # Nothing lit outside the predicted squares (a square drawn elsewhere would fail here).
    assert lum[~covered].max(initial=0.0) == 0.0
    return errors


@pytest.mark.parametrize("variant", fast_variants())
def test_rendered_squares_land_where_the_camera_model_projects_them(camera_stage, variant):
    name, track, path, squares = camera_stage
    job = render_frames(path, spp=16, variant=variant)
    assert (job.width, job.height) == (track.width, track.height)
    worst, measured = 0.0, 0
    for frame, image in job:
        errors = _measure(track, image, squares, frame)
        assert len(errors) >= 3, f"{name} frame {frame}: too few squares in view"
        worst = max(worst, max(errors))
        measured += len(errors)
    assert worst < MAX_ERROR_PX, f"{name} ({variant}): worst centroid error {worst:.3f} px"


def test_a_different_size_with_the_same_aspect_scales_the_projection(tmp_path):
    """--size 2× the shot: the same squares land at 2× the pixel coordinates."""
    track, path, squares = build_camera_stage("off_centre_rotated", tmp_path)
    big = CameraTrack(track.width * 2, track.height * 2, track.cam_to_world, track.focal_px * 2,
                      track.cx * 2, track.cy * 2, track.h_aperture)
    job = render_frames(path, size=(track.width * 2, track.height * 2), frames=range(0, 1), spp=8, variant="scalar_rgb")
    (_, image), = list(job)
    errors = _measure(big, image, squares, 0)
    assert len(errors) >= 3 and max(errors) < MAX_ERROR_PX


def test_look_at_camera_puts_the_target_at_the_principal_point(tmp_path):
    """The simplest case, stated plainly: what the camera looks at is at (cx, cy)."""
    eye, target = np.array([1.0, 2.0, 6.0]), np.array([0.0, 1.0, 0.0])
    track = CameraTrack(96, 72, look_at(eye, target)[None], np.array([100.0]), 40.0, 30.0)
    stage, layer = new_stage(tmp_path, track)
    half = 0.08
    quad(stage, "/Shot/Target", facing_square(target, track.cam_to_world[0], half))
    path = save(stage, layer)
    (_, image), = list(render_frames(path, spp=16, variant="scalar_rgb"))
    lum = image[:, :, 0]
    ys, xs = np.mgrid[0:72, 0:96]
    centroid = np.array([((xs + 0.5) * lum).sum(), ((ys + 0.5) * lum).sum()]) / lum.sum()
    assert np.linalg.norm(centroid - [40.0, 30.0]) < 0.25
