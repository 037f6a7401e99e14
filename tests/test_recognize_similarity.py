"""The phase-filtered similarity of eq. 8 (stages.recognize.similarity): model walkers matched
against their own edges, shifted, rotated and drowned in clutter."""

import math

import numpy as np
import pytest
import torch

from schemas.body import Body
from schemas.gait import load_gait_prior
from stages.recognize.maps import distance_map, model_phase_map
from stages.recognize.model_walker import (
    ViewGeometry,
    canonical_frame,
    model_edges,
    prior_model_walkers,
)
from stages.recognize.similarity import (
    chance_similarity,
    orientation_bins,
    phase_table,
    search_shifts,
    similarity,
)

BINS = 12
DPHI = math.radians(30)


@pytest.fixture(scope="module")
def templates():
    body = Body()
    frame = canonical_frame(body, 80.0)
    w = prior_model_walkers(load_gait_prior(), body, frame, 32, ViewGeometry(1, 6.0, -0.1, 0.0))
    edges = model_edges(w)
    gamma = distance_map(edges, 1.5, 4.0)
    phi = model_phase_map(w.coverage, 1.2)
    return {"edges": edges, "gamma": gamma, "phi": phi, "table": phase_table(gamma, phi, BINS, DPHI)}


def test_phase_table_layout_and_filter():
    gamma = torch.zeros((2, 3, 4))
    phi = torch.zeros((2, 3, 4))
    gamma[1, 2, 3] = 0.7
    phi[1, 2, 3] = math.radians(80)
    t = phase_table(gamma, phi, BINS, DPHI)
    assert t.shape == (BINS * 12, 2)
    col = t[:, 1].view(BINS, 3, 4)[:, 2, 3]
    centres = (np.arange(BINS) + 0.5) * 15.0
    passed = np.abs(centres - 80.0) <= 30.0
    assert np.allclose(col.numpy(), np.where(passed, 0.7, 0.0))
    assert float(t[:, 0].abs().sum()) == 0.0
    assert int(orientation_bins(torch.tensor([0.0, math.pi - 1e-6, math.radians(16)]), BINS)[2]) == 1


def test_search_shifts_are_a_disc_with_zero_first():
    s = search_shifts(3)
    assert s[0] == (0, 0) and len(s) == len(set(s)) == 29
    assert all(dx * dx + dy * dy <= 9.5 for dx, dy in s)
    assert search_shifts(0) == [(0, 0)]


def test_each_template_matches_its_own_edges_best(templates):
    edges, phi, table = templates["edges"], templates["phi"], templates["table"]
    res = similarity(edges, phi, table, BINS, search_shifts(2))
    s = res.s.numpy()
    count = s.shape[1]
    for i in range(count):
        assert s[i, i] == pytest.approx(1.0, abs=1e-5)  # every edge on a model edge, phase right
        assert int(np.argmax(s[i])) == i
        # The mirror pose shares the silhouette, not the occlusion contours: close but lower.
        assert s[i, (i + count // 2) % count] < s[i, i] - 0.02
    assert torch.equal(res.edge_count, edges.sum(dim=(1, 2)))


def test_translation_search_finds_the_shift(templates):
    edges, phi, table = templates["edges"], templates["phi"], templates["table"]
    i = 5
    moved = torch.roll(edges[i:i + 1], shifts=(-1, 2), dims=(1, 2))  # 2 px right, 1 px up
    pm = torch.roll(phi[i:i + 1], shifts=(-1, 2), dims=(1, 2))
    for shifts in (search_shifts(3), [(0, 0), (1, 0), (2, -1), (-1, 1)]):  # two-stage, single-stage
        res = similarity(moved, pm, table, BINS, shifts)
        assert int(res.s[0].argmax()) == i
        assert tuple(res.shift[0, i].tolist()) == (2, -1)
        assert float(res.s[0, i]) == pytest.approx(1.0, abs=1e-5)


def test_phase_filter_rejects_edges_at_the_wrong_orientation(templates):
    edges, phi, table = templates["edges"], templates["phi"], templates["table"]
    turned = torch.remainder(phi + math.pi / 2, math.pi)
    s = similarity(edges[:4], turned[:4], table, BINS, [(0, 0)]).s
    assert float(s.max()) < 0.25


def test_clutter_correction_centres_random_edges_on_zero(templates):
    gamma, table = templates["gamma"], templates["table"]
    g = torch.Generator().manual_seed(0)
    n, h, w = 8, gamma.shape[1], gamma.shape[2]
    region = torch.ones((n, h, w), dtype=torch.bool)
    edges = torch.rand((n, h, w), generator=g) < 0.08
    phi = torch.rand((n, h, w), generator=g) * math.pi
    raw = similarity(edges, phi, table, BINS, [(0, 0)]).s
    corrected = similarity(edges, phi, table, BINS, [(0, 0)], chance_similarity(region, gamma, DPHI)).s
    assert float(raw.mean()) > 0.02
    assert abs(float(corrected.mean())) < 0.01
    # A frame with no edges scores 0, not −chance.
    empty = similarity(torch.zeros((1, h, w), dtype=torch.bool), phi[:1], table, BINS, [(0, 0)],
                       chance_similarity(region[:1], gamma, DPHI)).s
    assert float(empty.abs().sum()) == 0.0


def test_table_size_is_checked(templates):
    with pytest.raises(ValueError, match="K·H·W"):
        similarity(templates["edges"][:1], templates["phi"][:1], templates["table"], BINS + 1, [(0, 0)])
