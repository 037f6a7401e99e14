"""The walker's silhouette made solid (stages.preprocess.silhouette) and frames whose mask
shrinks marked as partial views (walker_select.mark_shrunken_views)."""

import numpy as np

from stages.preprocess.silhouette import solid_silhouette
from stages.preprocess.types import WalkerTrack
from stages.preprocess.walker_select import mark_shrunken_views


def _walker(h: int = 100) -> np.ndarray:
    """A 100-px-tall stick walker: torso block, two legs apart (a big gap between them)."""
    m = np.zeros((140, 120), bool)
    m[20:70, 45:75] = True                      # torso
    for x in range(30):                          # legs spreading from the hips
        m[70 + x, 45 - x // 2:53 - x // 2] = True
        m[70 + x, 67 + x // 2:75 + x // 2] = True
    return m


def test_thin_gaps_close_and_small_holes_fill():
    m = _walker()
    broken = m.copy()
    broken[40:42, 45:75] = False                 # a camouflage gap across the torso
    broken[50:56, 55:62] = False                 # a hole inside it
    out = solid_silhouette(broken, close_frac=0.03, max_hole_frac=0.05)
    assert out[20:70, 45:75].all()
    assert out[broken].all()                     # never removes a pixel


def test_real_background_between_the_legs_stays_open():
    m = _walker()
    out = solid_silhouette(m, close_frac=0.03, max_hole_frac=0.05)
    assert not out[95:100, 55:65].any()          # the gap between the feet
    assert (out & ~m).sum() < 0.03 * m.sum()     # the closing adds little to a solid walker


def test_radius_scales_with_the_walker():
    small = np.zeros((60, 60), bool)
    small[10:30, 20:30] = True
    small[31:50, 20:30] = True                   # a 1-px gap in a 40-px walker
    assert solid_silhouette(small, close_frac=0.03, max_hole_frac=0.0)[30, 21:29].all()
    assert not solid_silhouette(small, close_frac=0.0, max_hole_frac=0.0)[30, 20:30].any()


def test_edge_and_empty_masks():
    assert not solid_silhouette(np.zeros((10, 10), bool), 0.05, 0.05).any()
    m = np.zeros((50, 50), bool)
    m[0:40, 0:8] = True                          # a walker cut by the frame's corner
    out = solid_silhouette(m, 0.05, 0.05)
    assert out[m].all() and not out[45:, :].any()


def _track(n: int) -> WalkerTrack:
    present = np.ones(n, bool)
    bbox = np.tile([0.0, 0.0, 40.0, 100.0], (n, 1))
    return WalkerTrack(present, present.copy(), bbox, np.zeros((n, 2)), 1, 1.0)


def test_shrunken_masks_are_partial_views_gait_swings_are_not():
    n = 90
    k = np.arange(n)
    areas = 4000 * (1 + 0.2 * np.sin(2 * np.pi * k / 18))    # a ±20 % gait swing
    areas[40:45] *= 0.5                                       # a tree hides half of her
    areas[70] = 300                                           # one failed mask
    out = mark_shrunken_views(_track(n), areas, fps=30.0)
    assert not out.fully_visible[40:45].any() and not out.fully_visible[70]
    assert out.fully_visible[:40].all() and out.fully_visible[45:70].all() and out.fully_visible[71:].all()
    assert "partly hidden" in out.notes[-1]


def test_no_drop_leaves_the_track_as_it_is():
    track = _track(30)
    assert mark_shrunken_views(track, np.full(30, 4000.0), fps=30.0) is track
