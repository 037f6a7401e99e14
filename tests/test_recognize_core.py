"""The recognize core end to end on fast synthetic frames (the model walker painted over a
textured background, no Mitsuba), plus the canonical geometry and warp, the plot and the config.

These check the algebra (geometry chain, mirroring, roll, streaming, fit); the Mitsuba-rendered
shots of tests/test_recognize_synth.py check it against a renderer that is not our own."""

import ast
import inspect
import math

import cv2
import numpy as np
import pytest

from pipeline.camera_model import CameraTrack, look_at
from schemas.body import Body
from schemas.gait import load_gait_prior
from stages.recognize.config import RecognizeConfig
from stages.recognize.core import (
    TemplateSets,
    WalkerGeometry,
    obliquity_groups,
    recognize,
    walker_geometry,
    warp_to_canonical,
)
from stages.recognize.model_walker import (
    ViewGeometry,
    canonical_frame,
    render_model_walkers,
)
from stages.recognize.plot import similarity_figure_png, write_similarity_plot
from stages.recognize.posture_fit import wrap_half

BODY = Body(1.70)
PRIOR = load_gait_prior()
# Grey level of each chain: torso/head, l_arm, r_arm, l_leg, r_leg (near and far limbs differ
# a little, as lit clothing does).
CHAIN_GREY = np.array([0.80, 0.62, 0.70, 0.20, 0.30])


def background(h: int, w: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 3.0)
    noise = (noise - noise.min()) / (noise.max() - noise.min())
    return 0.35 + 0.3 * noise


def synthetic_walk(n=100, period=31.0, phase=0.3, direction=1, roll_deg=0.0, size=(320, 240), seed=0):
    """Frames (uint8 RGB), masks and the exact WalkerGeometry of a painted model walker."""
    w, h = size
    ppm = 55.0 * (1.0 + 0.15 * np.sin(np.linspace(0, np.pi, n)))  # a zoom
    k = np.arange(n)
    root = np.stack([w / 2 + direction * (k - n / 2) * 1.2, np.full(n, 0.45 * h)], axis=1)
    c, s = math.cos(math.radians(roll_deg)), math.sin(math.radians(roll_deg))
    rot = np.array([[c, -s], [s, c]])
    axes = np.stack([rot @ np.diag([direction * q, -q]) for q in ppm])
    near = 1 if direction > 0 else -1
    view = ViewGeometry(near)
    poses = np.mod(phase + k / period, 1.0)
    fine = canonical_frame(BODY, 120.0)
    walkers = render_model_walkers(PRIOR.theta(poses), BODY, fine, view)
    bg = background(h, w, seed)
    frames, masks = [], []
    for i in range(n):
        cov = walkers.coverage[i].numpy()  # (5, H, W)
        grey_c = np.tensordot(CHAIN_GREY, cov, axes=1).astype(np.float32)
        alpha_c = cov.sum(axis=0).astype(np.float32)
        a = fine.canonical_to_image(root[i], axes[i])
        # Forward map for cv2 (pixel centres at integers): dst_cv = A·(src_cv + ½) + t − ½.
        m = np.concatenate([a[:, :2], (a[:, 2] + a[:, :2] @ [0.5, 0.5] - 0.5)[:, None]], axis=1)
        g = cv2.warpAffine(grey_c, m, (w, h), flags=cv2.INTER_LINEAR)
        al = cv2.warpAffine(alpha_c, m, (w, h), flags=cv2.INTER_LINEAR)
        img = bg * (1 - al) + g
        frames.append(np.repeat(np.clip(img * 255, 0, 255).astype(np.uint8)[:, :, None], 3, axis=2))
        masks.append(al > 0.5)
    geometry = WalkerGeometry(root, axes, np.ones(n, bool), view)
    return frames, masks, geometry, poses


@pytest.mark.parametrize("direction,roll", [(1, 0.0), (-1, 8.0)])
def test_recognize_recovers_period_and_phase_of_a_painted_walker(direction, roll):
    n, period, phase = 100, 31.0, 0.3
    frames, masks, geometry, truth = synthetic_walk(n, period, phase, direction, roll)
    cfg = RecognizeConfig(perspective=False, obliquity_step=0.0)
    res = recognize(iter(frames), geometry, BODY, PRIOR, 30.0, cfg, masks=iter(masks))
    assert res.similarity.shape == (n, cfg.poses)
    assert res.fit.period_frames == pytest.approx(period, rel=0.01)
    assert abs(wrap_half(res.fit.phase - phase)) < 0.02
    assert np.median(np.abs(wrap_half(2 * (res.p_sim - truth))) / 2) < 0.02
    assert res.fit.lr_confidence > 0.95
    assert res.theta_fit.shape == (n, 12)
    np.testing.assert_allclose(res.theta_fit, PRIOR.theta(res.fit.p_fit))
    assert res.anchors and all(abs(wrap_half(res.fit.p_fit[a])) < 0.5 / period + 1e-9 for a in res.anchors)


def test_recognize_without_masks_and_with_hidden_frames():
    n, period, phase = 100, 29.0, 0.8
    frames, _, geometry, _ = synthetic_walk(n, period, phase, 1, 0.0, seed=3)
    # The first 30 frames are blanked (walker absent) and flagged not fully visible.
    frames = [np.zeros_like(f) if i < 30 else f for i, f in enumerate(frames)]
    usable = np.arange(n) >= 30
    geometry = WalkerGeometry(geometry.root_px, geometry.axes, usable, geometry.view)
    res = recognize(frames, geometry, BODY, PRIOR, 30.0, RecognizeConfig(perspective=False, obliquity_step=0.0))
    assert (res.weight[:30] == 0).all() and (res.edge_count[:30] == 0).all()
    assert res.fit.period_frames == pytest.approx(period, rel=0.015)
    assert abs(wrap_half(res.fit.phase - phase)) < 0.03


def test_a_wrong_visibility_flag_and_short_masks_are_survived_with_notes():
    n, period = 80, 30.0
    frames, masks, geometry, _ = synthetic_walk(n, period, 0.5, 1, 0.0, seed=5)
    geometry = WalkerGeometry(geometry.root_px, geometry.axes, np.zeros(n, bool), geometry.view)
    res = recognize(frames, geometry, BODY, PRIOR, 30.0, RecognizeConfig(perspective=False), masks=masks[:50])
    assert res.fit.period_frames == pytest.approx(period, rel=0.015)
    assert any("fully visible" in note for note in res.notes)
    assert any("masks ended after 50 of 80" in note for note in res.notes)


def test_recognize_refuses_a_shot_without_a_walker():
    n = 20
    geometry = WalkerGeometry(np.full((n, 2), 100.0), np.tile(np.diag([50.0, -50.0]), (n, 1, 1)),
                              np.ones(n, bool), ViewGeometry())
    frames = [np.zeros((120, 160, 3), np.uint8)] * n
    with pytest.raises(ValueError, match="frames show the walker") as err:
        recognize(frames, geometry, BODY, PRIOR, 30.0)
    assert "--frames A:B" in str(err.value) and "\n" not in str(err.value)  # and what to do about it


def test_walker_geometry_from_a_camera():
    f, w, h = 400.0, 320, 240
    n = 3
    cams = np.stack([look_at(np.array([0.0, 1.0, 6.0]), np.array([0.0, 1.0, 0.0]))] * n)
    camera = CameraTrack(w, h, cams, np.full(n, f), w / 2, h / 2)
    root = np.array([[-1.0, 1.15, 0.0], [0.0, 1.15, 0.0], [1.0, 1.15, 0.0]])
    for facing in (1, -1):
        g = walker_geometry(camera, root, np.tile([facing, 0.0, 0.0], (n, 1)), scale_xy=(0.5, 0.5))
        px, _ = camera.project(root, 1)
        np.testing.assert_allclose(g.root_px[1], px[1] * 0.5)
        np.testing.assert_allclose(g.axes[1], np.diag([facing * f / 6 * 0.5, -f / 6 * 0.5]), rtol=1e-3, atol=1e-6)
        assert g.view.near_side == facing  # the right side faces a camera at +Z when walking +X
        assert g.view.distance_m == pytest.approx(6.0)
        assert g.view.height_m == pytest.approx(-0.15)
        # Camera ahead of the walker (walking towards it): positive obliquity.
        np.testing.assert_allclose(g.obliquity, facing * np.array([1.0, 0.0, -1.0]) / 6.0)


def test_warp_puts_the_root_at_the_canonical_root():
    frame = canonical_frame(BODY, 80.0)
    img = np.zeros((200, 300), np.uint8)
    img[100, 150] = 255  # pixel centre (150.5, 100.5)
    axes = np.diag([frame.px_per_m, -frame.px_per_m])  # 1:1 scale
    a = frame.canonical_to_image(np.array([150.5, 100.5]), axes)
    grey, inside, mask = warp_to_canonical(np.repeat(img[:, :, None], 3, axis=2), a, frame, img > 0)
    y, x = np.unravel_index(np.argmax(grey), grey.shape)
    assert (x + 0.5, y + 0.5) == pytest.approx(frame.root_px, abs=0.51)
    assert mask[y, x] and mask.sum() == 1 and inside.all()
    # Off the image, nothing is inside.
    far = frame.canonical_to_image(np.array([5000.0, 100.0]), axes)
    _, inside2, _ = warp_to_canonical(img, far, frame)
    assert not inside2.any()


def test_plot_is_a_png(tmp_path):
    frames, masks, geometry, _ = synthetic_walk(60, 30.0, 0.1, 1, 0.0)
    res = recognize(frames, geometry, BODY, PRIOR, 30.0, RecognizeConfig(perspective=False, obliquity_step=0.0),
                    masks=masks)
    png = similarity_figure_png(res)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000
    out = tmp_path / "report" / "recognize_similarity.png"
    write_similarity_plot(out, res, frames=[0, 10])
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".walkcap-tmp-")]


def test_every_config_field_is_documented_and_checked():
    tree = ast.parse(inspect.getsource(RecognizeConfig))
    body = tree.body[0].body
    for i, node in enumerate(body):
        if isinstance(node, ast.AnnAssign):
            nxt = body[i + 1]
            assert isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant), node.target.id
            assert len(nxt.value.value) > 40, node.target.id
    for bad in ({"poses": 4}, {"delta_phi_deg": 0.0}, {"canny_low": 0.8}, {"period_range_s": (2.0, 1.0)},
                {"fit_tolerance": 0.3}, {"obliquity_step": -0.1}):
        with pytest.raises(ValueError):
            RecognizeConfig(**bad)


def test_template_sets_are_built_on_demand_and_kept_two_at_a_time():
    built = []

    def build(g):
        built.append(g)
        return f"set {g}"

    sets = TemplateSets(build, [3, -1, 0, 3], capacity=2)
    assert list(sets) == [-1, 0, 3] and len(sets) == 3 and built == []
    assert sets[0] == "set 0" and sets[0] == "set 0" and built == [0]
    sets[3]
    sets[0]  # the most recent two stay: 3 and 0
    sets[-1]  # evicts 3, the least recently used
    assert built == [0, 3, -1]
    sets[0]
    sets[3]  # rebuilt
    assert built == [0, 3, -1, 3] and sets.builds == 4
    with pytest.raises(KeyError):
        sets[7]


def test_template_sets_build_one_set_ahead_in_a_worker():
    import threading

    built = []

    def build(g):
        built.append((g, threading.current_thread() is threading.main_thread()))
        return f"set {g}"

    with TemplateSets(build, [0, 1, 2], capacity=2, prefetch=True) as sets:
        assert sets[0] == "set 0"
        sets.prefetch(1)
        sets.prefetch(2)  # one set ahead at most: ignored while 1 is being built
        sets.prefetch(0)  # kept already: ignored
        assert sets[1] == "set 1" and sets[2] == "set 2"
        assert built == [(0, True), (1, False), (2, True)] and sets.builds == 3
    assert sets._pool is None  # the worker is stopped on leaving the block
    plain = TemplateSets(build, [0, 1], capacity=2)
    plain.prefetch(1)  # without prefetch: builds nothing until asked
    assert len(built) == 3 and plain[1] == "set 1" and built[-1] == (1, True)


def test_unusable_frames_take_the_usable_frames_groups():
    n = 6
    obliquity = np.array([-0.9, -0.3, 0.0, 0.16, 0.31, 1.2])
    usable = np.array([False, True, True, True, False, False])
    g = WalkerGeometry(np.zeros((n, 2)), np.tile(np.eye(2), (n, 1, 1)), usable, ViewGeometry(), obliquity)
    assert obliquity_groups(g, 0.15).tolist() == [-2, -2, 0, 1, 1, 1]
    everywhere = WalkerGeometry(g.root_px, g.axes, np.zeros(n, bool), ViewGeometry(), obliquity)
    assert obliquity_groups(everywhere, 0.15).tolist() == [-6, -2, 0, 1, 2, 8]
    assert obliquity_groups(g, 0.0).tolist() == [0] * n
