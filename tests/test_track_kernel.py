"""stages.track.kernel (the Gauss-Newton loop's structure-of-arrays arithmetic) against the
reference formulas it restates: manipulator's plane points, projection and eq. 14 Jacobian,
and parts' signed distance. The kernel claims the same bits, term by term; the track stage's
output on the real clip was unchanged by it, and this keeps it so."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.camera_model import CameraTrack, look_at
from schemas.body import Body
from schemas.gait import load_gait_prior
from stages.track import kernel
from stages.track.config import TrackConfig
from stages.track.core import build_model
from stages.track.manipulator import (
    chain_homographies,
    chain_pose,
    chain_rule,
    plane_jacobian,
    plane_points,
    project,
)
from stages.track.parts import PART_CHAIN, chain_lateral_offsets, part_signed_distance

BODY = Body(1.7)


def _h_parts(distance: float) -> np.ndarray:
    cam = CameraTrack(640, 360, look_at(np.array([0.4, 1.3, distance]), np.array([0.0, 1.0, 0.0]))[None],
                      np.array([520.0]), 320.0, 180.0)
    root = np.array([[0.0, 0.674 * 1.7, 0.0]])
    return chain_homographies(cam, root, np.array([[1.0, 0.0, 0.0]]), chain_lateral_offsets(BODY))[0][PART_CHAIN]


@pytest.mark.parametrize("pose, distance", [(0.1, 3.0), (0.45, 5.0), (0.8, 8.0)])
def test_kernel_gives_the_reference_formulas_bits(pose, distance):
    rng = np.random.default_rng(int(pose * 100))
    model = build_model(BODY, 1, 520.0 / distance, TrackConfig())
    h = _h_parts(distance)
    q = np.concatenate([[0.01, -0.02], load_gait_prior().theta(np.array([pose]))[0]]) + rng.normal(0, 0.02, 14)
    pts = kernel.PointSet.of(model.outline.points, model.outline.part, kernel.transposed_homographies(h),
                             model.outline.normal)
    cp = chain_pose(q, model.body)
    p = kernel.plane(cp, pts)
    p_ref, joints_ref, _ = plane_points(q, model.body, model.outline.points, model.outline.part)
    np.testing.assert_array_equal(p.T, p_ref)
    x, dxdp = kernel.project(pts.h, p)
    x_ref, dxdp_ref = project(h[model.outline.part], p_ref)
    np.testing.assert_array_equal(x.T, x_ref)
    np.testing.assert_array_equal(np.moveaxis(dxdp, -1, 0), dxdp_ref)
    jac_ref = chain_rule(dxdp_ref, plane_jacobian(p_ref, joints_ref, model.outline.part))
    for active in (np.array([0, 1, 2, 3]), np.array([4, 5, 8, 9, 10]), np.arange(14)):
        cols = kernel.Columns.of(active)
        jac = kernel.jacobian(p, dxdp, cp, cols, cols.ancestors(pts.part))
        want = jac_ref[:, :, active]  # (S, 2, K)
        np.testing.assert_array_equal(np.moveaxis(jac, -1, 0), want)
        grad = rng.normal(size=(len(p_ref), 2))  # residual rows: the image gradient times ∂x/∂q
        np.testing.assert_array_equal(kernel.rows(grad.T.copy(), jac),
                                      grad[:, 0:1] * want[:, 0] + grad[:, 1:2] * want[:, 1])
    local = rng.normal(0.0, 0.1, (500, 2))
    part = rng.integers(0, 12, 500)
    np.testing.assert_array_equal(
        kernel.part_distance(kernel.shape_table(model.shape), local[:, 0].copy(), local[:, 1].copy(), part),
        part_signed_distance(model.shape, local[None], part)[0])
