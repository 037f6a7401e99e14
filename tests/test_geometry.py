"""Part meshes: closed, outward-facing, UVs in range, the seam duplicated."""

import numpy as np
import pytest

from schemas.body import JOINT_NAMES, Body
from schemas.geometry import part_mesh


@pytest.mark.parametrize("j", range(12), ids=JOINT_NAMES)
def test_part_mesh_is_closed_and_outward(j):
    mesh = part_mesh(Body().part(j))
    p, t = mesh.points, mesh.triangles
    n = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
    assert (np.linalg.norm(n, axis=1) > 0).all()  # no degenerate triangles
    # Divergence theorem: the signed volume of a closed outward mesh is positive.
    volume = np.einsum("ij,ij->i", p[t[:, 0]], np.cross(p[t[:, 1]], p[t[:, 2]])).sum() / 6.0
    assert volume > 0
    # Closed up to the duplicated seam: weld coincident points, then every edge has 2 faces.
    _, weld = np.unique(np.round(p, 9), axis=0, return_inverse=True)
    tw = weld.reshape(-1)[t]
    edges = np.sort(np.concatenate([tw[:, [0, 1]], tw[:, [1, 2]], tw[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 2).all()
    assert mesh.uv.min() >= 0 and mesh.uv.max() <= 1


def test_cone_spans_its_axis_plus_caps():
    spec = Body(1.0).part(JOINT_NAMES.index("l_thigh"))
    pts = part_mesh(spec).points
    assert pts[:, 1].min() == pytest.approx(spec.start[1] - spec.cap_lengths[0])
    assert pts[:, 1].max() == pytest.approx(spec.end[1] + spec.cap_lengths[1])
    assert pts[:, 2].max() == pytest.approx(max(spec.start_radii[1], spec.end_radii[1]))
