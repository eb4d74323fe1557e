from __future__ import annotations

import numpy as np
from helpers import box_grid, curved_grid

import curvisplat as cs


def test_jacobian_of_an_affine_grid_is_its_matrix():
    m = np.array([[2.0, 0.5, 0.0], [0.0, 1.0, -0.3], [0.1, 0.0, 3.0]])
    ijk = np.stack(np.meshgrid(*[np.arange(n, dtype=float) for n in (4, 3, 5)], indexing="ij"), -1)
    jac = cs.jacobian(ijk @ m.T)
    assert jac.shape == (4, 3, 5, 3, 3)
    np.testing.assert_allclose(jac, np.broadcast_to(m, jac.shape), atol=1e-12)


def test_jacobian_uses_one_sided_differences_at_borders():
    x = np.array([0.0, 1.0, 3.0, 6.0])
    pts = np.zeros((4, 2, 2, 3))
    pts[..., 0] = x[:, None, None]
    pts[:, 1, :, 1] = 1
    pts[:, :, 1, 2] = 1
    jac = cs.jacobian(pts)
    np.testing.assert_allclose(jac[:, 0, 0, 0, 0], [1.0, 1.5, 2.5, 3.0])


def test_grid_size_takes_the_smaller_neighbour_distance():
    x = np.array([0.0, 1.0, 3.0, 6.0])
    pts = np.zeros((4, 2, 2, 3))
    pts[..., 0] = x[:, None, None]
    pts[:, 1, :, 1] = 2.0
    pts[:, :, 1, 2] = 0.5
    s = cs.grid_size(pts)
    np.testing.assert_allclose(s[:, 0, 0, 0], [1.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(s[..., 1], 2.0)
    np.testing.assert_allclose(s[..., 2], 0.5)


def test_scalar_variance_matches_the_definition():
    v = np.zeros((4, 2, 2))
    v[:, :, :] = np.array([0.0, 1.0, 3.0, 6.0])[:, None, None]
    sigma = cs.scalar_variance(v)
    np.testing.assert_allclose(sigma[:, 0, 0, 0], [1.0, (1 + 4) / 2, (4 + 9) / 2, 9.0])
    np.testing.assert_allclose(sigma[..., 1:], 0.0)


def test_cell_quality_of_a_box():
    q = cs.cell_quality(box_grid((3, 3, 3), (2.0, 4.0, 1.0)))
    assert q.min_edge == 0.5 and q.max_edge == 2.0 and q.edge_ratio == 4.0
    assert q.degenerate_cells == 0 and q.inverted_cells == 0
    assert q.orientation == "right-handed"


def test_cell_quality_finds_degenerate_and_inverted_cells():
    g = box_grid((4, 3, 3))
    pts = g.points.copy()
    pts[1, 0, 0] = pts[0, 0, 0]  # collapse an edge of cell (0, 0, 0)
    pts[3, 2, 2] = pts[2, 2, 2] - np.array([0.3, 0.0, 0.0])  # fold cell (2, 1, 1) inside out
    q = cs.cell_quality(pts)
    assert q.degenerate_cells == 1
    assert q.inverted_cells == 1
    assert q.min_edge == 0.0 and not np.isfinite(q.edge_ratio)


def test_left_handed_grid_is_not_all_inverted():
    g = curved_grid()
    q = cs.cell_quality(g.points[::-1])
    assert q.orientation == "left-handed" and q.inverted_cells == 0


def test_blunt_fin_known_quality(blunt_fin):
    q = cs.cell_quality(blunt_fin)
    # the first eta edge on the line j = 0, k = 0 has zero length for i >= 1: 39 cells
    assert q.degenerate_cells == 39 and q.inverted_cells == 0
    assert q.max_edge > 3.0
