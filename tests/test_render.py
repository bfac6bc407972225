import numpy as np
import pytest

from ogvla_model.cloud import PointCloud, Workspace
from ogvla_model.ortho import canonical_views
from ogvla_model.render import render_views

WS = Workspace((-0.5, -0.5, 0.0, 0.5, 0.5, 1.0))  # a 1 m cube centred at (0, 0, 0.5)


def cloud_of(points, colors=None):
    points = np.asarray(points, np.float32).reshape(-1, 3)
    colors = np.full(points.shape, 255, np.uint8) if colors is None else np.asarray(colors, np.uint8).reshape(-1, 3)
    return PointCloud(points, colors)


def test_point_lands_on_expected_pixel_per_view():
    """Pins the GUIDE's axis table: front right=+y up=+z; top right=-y up=+x; left right=-x up=+z;
    right right=+x up=+z. At 100 px over 1 m, 1 cm = 1 px; the cube centre is pixel edge 50."""
    cams = {c.name: c for c in canonical_views(WS, resolution=100)}
    p = np.array([[0.105, 0.205, 0.805]])  # +10.5 cm x, +20.5 cm y, +30.5 cm above centre
    expect = {  # (col, row)
        "front": (50 + 20.5, 50 - 30.5),
        "top": (50 - 20.5, 50 - 10.5),
        "left": (50 - 10.5, 50 - 30.5),
        "right": (50 + 10.5, 50 - 30.5),
    }
    for name, (col, row) in expect.items():
        uv, depth = cams[name].project(p)
        np.testing.assert_allclose(uv[0], [col, row], atol=1e-9, err_msg=name)
    # depth from each near face: front camera sits at x=+0.5 looking -x
    assert cams["front"].project(p)[1][0] == pytest.approx(0.5 - 0.105)
    assert cams["top"].project(p)[1][0] == pytest.approx(1.0 - 0.805)
    assert cams["left"].project(p)[1][0] == pytest.approx(0.5 - 0.205)
    assert cams["right"].project(p)[1][0] == pytest.approx(0.5 + 0.205)

    views = render_views(cloud_of(p), list(cams.values()), splat_radius=0)
    for i, name in enumerate(views.names):
        col, row = expect[name]
        lit = np.argwhere(views.depth[i] > 0)
        np.testing.assert_array_equal(lit, [[int(row), int(col)]], err_msg=name)


def test_ortho_unproject_inverts_project(rng):
    pts = rng.uniform(WS.lo, WS.hi, (100, 3))
    for cam in canonical_views(WS, resolution=(60, 80)):
        uv, d = cam.project(pts)
        np.testing.assert_allclose(cam.unproject(uv, d), pts, atol=1e-9)


def test_ortho_pose_matches_projection():
    """T_world_cam (OpenCV axes) is consistent with project(): camera-frame x/y scale to pixels."""
    for cam in canonical_views(WS, resolution=100):
        p = np.array([0.1, -0.2, 0.7])
        cam_pt = np.linalg.inv(cam.T_world_cam) @ np.append(p, 1)
        uv, d = cam.project(p[None])
        assert cam_pt[2] == pytest.approx(d[0])
        assert cam_pt[0] / cam.metres_per_pixel + 50 == pytest.approx(uv[0, 0])
        assert cam_pt[1] / cam.metres_per_pixel + 50 == pytest.approx(uv[0, 1])
        assert np.linalg.det(cam.T_world_cam[:3, :3]) == pytest.approx(1.0)


def test_zbuffer_keeps_nearest_of_two_points_on_one_ray():
    far, near = [0.0, 0.0, 0.2], [0.0, 0.0, 0.8]  # the top view looks down: higher z is nearer
    cloud = cloud_of([far, near], [[10, 10, 10], [200, 100, 50]])
    top = [c for c in canonical_views(WS, resolution=64) if c.name == "top"]
    for order in (cloud, PointCloud(cloud.points[::-1].copy(), cloud.colors[::-1].copy())):
        v = render_views(order, top, splat_radius=0)
        lit = v.depth[0] > 0
        assert lit.sum() == 1
        np.testing.assert_array_equal(v.rgb[0][lit], [[200, 100, 50]])
        assert v.depth[0][lit][0] == pytest.approx(1.0 - 0.8, abs=1e-6)


def test_splat_radius_and_background():
    cloud = cloud_of([[0.0, 0.0, 0.5]], [[1, 2, 3]])
    front = [c for c in canonical_views(WS, resolution=64) if c.name == "front"]
    for r, n in ((0, 1), (1, 9), (2, 21)):
        v = render_views(cloud, front, splat_radius=r, background=(9, 9, 9))
        assert (v.depth[0] > 0).sum() == n
        assert (v.rgb[0] == [1, 2, 3]).all(-1).sum() == n
        assert (v.rgb[0] == [9, 9, 9]).all(-1).sum() == 64 * 64 - n
    # a near point's splat covers a far neighbour's pixel, not the other way round
    two = cloud_of([[0.0, 0.0, 0.5], [0.3, 1 / 64, 0.5]], [[1, 1, 1], [2, 2, 2]])  # 2nd is nearer (x larger)
    v = render_views(two, front, splat_radius=1)
    assert (v.rgb[0] == 2).all(-1).sum() == 9 and (v.rgb[0] == 1).all(-1).sum() == 3


def test_points_outside_the_cube_are_not_drawn():
    cloud = cloud_of([[0.0, 0.0, 1.5], [0.0, 0.9, 0.5]])
    v = render_views(cloud, canonical_views(WS, resolution=32))
    assert not (v.depth > 0).any()


def test_bad_view_names_and_resolution():
    with pytest.raises(ValueError, match=r"unknown view names \['back'\]; valid"):
        canonical_views(WS, names=("front", "back"))
    with pytest.raises(ValueError, match="resolution must be positive"):
        canonical_views(WS, resolution=0)
