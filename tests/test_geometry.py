import numpy as np
import pytest

from ogvla_model.cloud import PointCloud, Workspace, crop, fuse, project, unproject
from ogvla_model.frame import Frame, Observation, depth_from_units
from ogvla_model.synthetic import Box, intrinsics, look_at, ray_cast

K = intrinsics(64, 48, 60.0)


def make_frame(name="cam", depth=None, K=K, T=None, shape=(48, 64)):
    depth = np.full(shape, 1.0, np.float32) if depth is None else depth
    return Frame(name, np.zeros(shape + (3,), np.uint8), depth, K, np.eye(4) if T is None else T)


def test_project_unproject_round_trip(rng):
    T = look_at((1.0, 0.5, 0.8), (0.0, 0.0, 0.0))
    depth = rng.uniform(0.5, 2.0, (48, 64)).astype(np.float32)
    f = make_frame(depth=depth, T=T)
    cloud = unproject(f)
    assert len(cloud) == 48 * 64
    uv, z = project(cloud.points, f.K, f.T_world_cam)
    rows, cols = np.nonzero(f.valid)
    np.testing.assert_allclose(uv[:, 0], cols + 0.5, atol=1e-3)  # pixel centres
    np.testing.assert_allclose(uv[:, 1], rows + 0.5, atol=1e-3)
    np.testing.assert_allclose(z, depth[rows, cols], rtol=1e-5)


def test_unproject_principal_point_lies_on_optical_axis():
    K = np.array([[100.0, 0, 2.0], [0, 100.0, 2.0], [0, 0, 1]])  # centre of pixel (1,1) is (1.5,1.5)
    T = np.eye(4)
    T[:3, 3] = [1, 2, 3]
    f = Frame("c", np.zeros((4, 4, 3), np.uint8), np.full((4, 4), 2.0, np.float32), K, T)
    pts = unproject(f).points.reshape(4, 4, 3)
    # pixel (r=1, c=1) centre at (1.5, 1.5): x = (1.5 - 2) / 100 * 2 = -0.01
    np.testing.assert_allclose(pts[1, 1], [1 - 0.01, 2 - 0.01, 5.0], atol=1e-6)


def test_two_cameras_fuse_onto_box_faces():
    box = Box((0.0, 0.0, 0.1), (0.2, 0.3, 0.2), (200, 50, 50))
    Kc = intrinsics(160, 120, 50.0)
    frames = []
    for name, eye in (("a", (0.9, 0.6, 0.7)), ("b", (-0.7, -0.8, 0.6))):
        T = look_at(eye, box.center)
        rgb, depth = ray_cast([box], Kc, T, (120, 160))
        frames.append(Frame(name, rgb, depth, Kc, T))
    cloud = fuse(frames)
    assert len(cloud) > 2000
    lo = np.asarray(box.center) - np.asarray(box.size) / 2
    hi = np.asarray(box.center) + np.asarray(box.size) / 2
    # distance of each point to the box surface: inside/outside, the nearest face
    d_face = np.min(np.minimum(np.abs(cloud.points - lo), np.abs(cloud.points - hi)), axis=1)
    inside_slab = np.all((cloud.points > lo - 1e-3) & (cloud.points < hi + 1e-3), axis=1)
    assert inside_slab.all()
    assert np.max(d_face) < 1e-3
    # both cameras contribute points from different faces
    faces_seen = {tuple(np.isclose(cloud.points, v, atol=1e-4).any(0)) for v in (lo, hi)}
    assert len(faces_seen) == 2


def test_crop_drops_exactly_outside_points(rng):
    pts = rng.uniform(-1, 1, (5000, 3)).astype(np.float32)
    cloud = PointCloud(pts, np.zeros((5000, 3), np.uint8))
    ws = Workspace((-0.5, -0.2, 0.0, 0.5, 0.6, 0.9))
    out = crop(cloud, ws)
    expect = np.all((pts >= ws.lo) & (pts <= ws.hi), axis=1)
    assert len(out) == expect.sum()
    np.testing.assert_array_equal(out.points, pts[expect])


def test_nan_and_inf_depth_are_missing_not_errors():
    depth = np.full((48, 64), 1.0, np.float32)
    depth[0, :] = np.nan
    depth[1, :] = np.inf
    depth[2, :] = -1.0
    depth[3, :] = 0.0
    cloud = unproject(make_frame(depth=depth))
    assert len(cloud) == (48 - 4) * 64
    assert np.all(np.isfinite(cloud.points))


def test_frame_with_no_valid_depth_names_camera():
    with pytest.raises(ValueError, match=r"frame 7, camera 'wrist': no valid depth"):
        fuse([make_frame("ok"), make_frame("wrist", depth=np.full((48, 64), np.nan, np.float32))], frame_index=7)


def test_all_points_outside_workspace():
    ws = Workspace((5, 5, 5, 6, 6, 6))
    with pytest.raises(ValueError, match=r"all 3072 points lie outside the workspace \[5.0, 5.0, 5.0, 6.0, 6.0, 6.0\]"):
        fuse([make_frame()], ws)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(depth=np.ones((10, 10), np.float32)), r"camera 'cam': depth shape \(10, 10\) does not match rgb shape \(48, 64\)"),
        (dict(K=np.diag([0.0, 100.0, 1.0])), r"camera 'cam': K focal lengths must be positive"),
        (dict(K=np.diag([-5.0, 100.0, 1.0])), r"camera 'cam': K focal lengths must be positive"),
        (dict(K=np.full((3, 3), np.nan)), r"camera 'cam': K has non-finite"),
        (dict(T=np.diag([2.0, 1, 1, 1])), r"camera 'cam': T_world_cam is not rigid"),
        (dict(T=np.diag([1.0, 1, -1, 1])), r"camera 'cam': T_world_cam is not rigid"),
        (dict(T=np.full((4, 4), np.inf)), r"camera 'cam': T_world_cam has non-finite"),
        (dict(depth=np.ones((48, 64), np.uint16)), r"camera 'cam': depth is uint16; integer depth needs a declared scale"),
    ],
)
def test_bad_frames_raise_naming_camera_and_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_frame(**kwargs)


def test_uint16_depth_needs_declared_scale():
    raw = np.full((4, 4), 5000, np.uint16)
    with pytest.raises(ValueError, match="without a declared scale"):
        depth_from_units(raw, None, where="camera 'tum'")
    np.testing.assert_allclose(depth_from_units(raw, 1 / 5000), 1.0)


def test_observation_rejects_duplicate_cameras():
    with pytest.raises(ValueError, match="duplicate camera names"):
        Observation((make_frame("a"), make_frame("a")))


def test_real_tum_frame_fuses(rng):
    """Real sensor noise: a TUM frame (assumed TUM default intrinsics, identity pose)."""
    from PIL import Image

    from conftest import SHARED_DATA

    root = SHARED_DATA / "tum-format-sample"
    if not root.exists():
        pytest.skip("shared/data not present")
    name = sorted((root / "depth").iterdir())[0].name
    raw = np.asarray(Image.open(root / "depth" / name))
    rgb = np.asarray(Image.open(root / "rgb" / name).convert("RGB"))
    assert raw.dtype == np.uint16
    Kt = np.array([[525.0, 0, 319.5], [0, 525.0, 239.5], [0, 0, 1]])
    f = Frame("tum", rgb, depth_from_units(raw, 1 / 5000, "camera 'tum'"), Kt, np.eye(4))
    cloud = unproject(f)
    assert len(cloud) == np.count_nonzero(raw)  # holes (0) are dropped, nothing else
    assert 0.3 < np.median(cloud.points[:, 2]) < 5.0
