"""Codec accuracy targets (issue: action<->image codec). Sizes at 224 px: 1 px = workspace side / 224."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ogvla_model.codec.noise import corrupt
from ogvla_model.cloud import PointCloud, Workspace, fuse
from ogvla_model.codec import IMAGE_MODES, CodecSpec, augment, decode, decode_heatmaps, encode
from ogvla_model.codec.argmax3d import argmax_dense, argmax_voxel, axis_maps
from ogvla_model.keyframe import Keyframe
from ogvla_model.ortho import canonical_views
from ogvla_model.render import render_views
from ogvla_model.synthetic import TABLE_WORKSPACE as WS
from ogvla_model.synthetic import tabletop_observation

CAMS = canonical_views(WS, resolution=224)
MPP = CAMS[0].metres_per_pixel
GIMBAL_MARGIN = np.radians(10)


@pytest.fixture(scope="module")
def views():
    return render_views(fuse(tabletop_observation(0).frames, WS), CAMS)


def angle_errors_deg(a: Keyframe, b: Keyframe) -> np.ndarray:
    d = np.asarray(a.euler) - np.asarray(b.euler)
    return np.degrees(np.abs((d + np.pi) % (2 * np.pi) - np.pi))


def random_keyframes(rng, n, spec, views, gimbal=False):
    """Random keyframes inside the workspace that the codec can draw, with their drawings."""
    out = []
    while len(out) < n:
        p = rng.uniform(WS.lo, WS.hi)
        y_hi = np.pi / 2 if gimbal else np.pi / 2 - GIMBAL_MARGIN
        e = rng.uniform([-np.pi, -y_hi, -np.pi], [np.pi, y_hi, np.pi])
        kf = Keyframe.from_euler(p, e, bool(rng.integers(2)))
        try:
            out.append((kf, encode(kf, CAMS, WS, spec, views.rgb)))
        except ValueError as err:
            assert "gripper-disc corner" in str(err)  # the only refusal inside the workspace
    return out


def full_radius(drawn, spec):
    r = np.linalg.norm(drawn.rotation_px - drawn.translation_px, axis=1)
    return bool(np.all(r >= spec.rotation_radius(224) - 1e-6))


@pytest.mark.parametrize("mode", IMAGE_MODES)
def test_clean_round_trip(mode, views, rng):
    spec = CodecSpec(mode=mode)
    pos, rot_full, rot_all, grip = [], [], [], []
    for kf, drawn in random_keyframes(rng, 60, spec, views):
        d = decode(drawn.images, CAMS, spec, views.rgb)
        pos.append(np.linalg.norm(d.keyframe.position - kf.position) / MPP)
        grip.append(d.keyframe.gripper_open == kf.gripper_open)
        err = angle_errors_deg(d.keyframe, kf).max()
        rot_all.append(err)
        if full_radius(drawn, spec):
            rot_full.append(err)
        else:  # border rule: a shortened radius may cost precision, but never silently
            assert err <= 2.0 or d.rotation_confidence < 0.3, (err, d.rotation_confidence)
    pos = np.asarray(pos)
    assert np.median(pos) <= 0.5 and pos.max() <= 1.5, pos
    assert len(rot_full) >= 30 and max(rot_full) <= 2.0  # every hotspot at the paper's radius
    assert np.mean(np.asarray(rot_all) <= 2.0) >= 0.9, sorted(rot_all)[-8:]
    assert all(grip)


@pytest.mark.parametrize("mode", IMAGE_MODES)
def test_noisy_blurred_round_trip(mode, views):
    rng = np.random.default_rng(7)
    spec = CodecSpec(mode=mode)
    pos, rot = [], []
    for kf, drawn in random_keyframes(rng, 40, spec, views):
        d = decode(corrupt(drawn.images, rng), CAMS, spec, views.rgb)
        pos.append(np.linalg.norm(d.keyframe.position - kf.position) / MPP)
        if full_radius(drawn, spec):
            rot.append(angle_errors_deg(d.keyframe, kf).max())
        assert d.keyframe.gripper_open == kf.gripper_open
    assert np.median(pos) <= 1.0
    assert np.median(rot) <= 5.0 and np.percentile(rot, 90) <= 5.0


def test_gimbal_lock_is_judged_by_geodesic_error(views, rng):
    """Within 10° of y = ±90° the x/z split is not unique; the rotation itself still round-trips."""
    spec = CodecSpec()
    for _ in range(10):
        y = rng.choice([-1, 1]) * (np.pi / 2 - rng.uniform(0, GIMBAL_MARGIN))
        kf = Keyframe.from_euler(rng.uniform(WS.lo + 0.2, WS.hi - 0.2), [rng.uniform(-3, 3), y, rng.uniform(-3, 3)], True)
        d = decode(encode(kf, CAMS, WS, spec, views.rgb).images, CAMS, spec, views.rgb)
        assert d.keyframe.rotation_error_deg(kf) <= 3.0


def test_moved_hotspot_in_one_view_is_outvoted_and_flagged(views):
    """The paper's Fig. 4 failure: one view's translation hotspot is elsewhere."""
    spec = CodecSpec(mode="black")
    kf = Keyframe.from_euler([0.2, 0.1, 0.25], [0.3, 0.2, -0.4], False)
    drawn = encode(kf, CAMS, WS, spec)
    heat = drawn.heatmaps.copy()
    # move the 'left' view's translation hotspot 40 px away
    heat[2, 0] = np.roll(heat[2, 0], (25, -31), axis=(0, 1))
    d = decode_heatmaps(heat, CAMS, spec)
    assert np.linalg.norm(d.keyframe.position - kf.position) / MPP <= 1.0
    assert d.odd_views == ["left"]
    left = d.views[2]
    assert left.reprojection_error_px > 30 and d.views[0].reprojection_error_px < 1


def test_mean_decoder_is_selectable(views):
    spec = CodecSpec(mode="black", combine="mean")
    kf = Keyframe.from_euler([0.0, -0.2, 0.3], [0.1, 0.2, 0.3], True)
    d = decode(encode(kf, CAMS, WS, spec).images, CAMS, spec)
    assert np.linalg.norm(d.keyframe.position - kf.position) / MPP <= 1.0


def test_branch_and_bound_matches_dense_reference(views, rng):
    spec = CodecSpec()
    for kf, drawn in random_keyframes(rng, 8, spec, views):
        noisy = corrupt(drawn.images, rng)
        for images in (drawn.images, noisy):
            a = decode(images, CAMS, spec, views.rgb)
            b = decode(images, CAMS, spec, views.rgb, search="dense")
            np.testing.assert_array_equal(a.voxel_index, b.voxel_index)
    # multi-modal: two consistent candidates far apart, the weaker one drawn first in every view
    black = CodecSpec(mode="black")
    a = encode(Keyframe.from_euler([0.5, 0.3, 0.4], [0, 0, 0], True), CAMS, WS, black).heatmaps[:, 0]
    b = encode(Keyframe.from_euler([-0.1, -0.3, 0.1], [0, 0, 0], True), CAMS, WS, black).heatmaps[:, 0]
    for weak, strong in ((0.95 * a, b), (0.95 * b, a)):
        am = axis_maps(np.maximum(weak, strong), CAMS)
        best = argmax_voxel(am)[0]
        np.testing.assert_array_equal(best, argmax_dense(am))
        np.testing.assert_array_equal(best, argmax_dense(axis_maps(strong, CAMS)))


def test_all_zero_heatmaps_decode_with_zero_confidence():
    spec = CodecSpec(mode="black")
    d = decode(np.zeros((4, 224, 224, 3), np.uint8), CAMS, spec)
    assert np.all(np.isfinite(d.keyframe.position))
    assert d.confidence < 1e-3 and d.rotation_confidence < 1e-3
    assert d.odd_views == ["front", "top", "left", "right"]


def test_score_volume_peaks_at_the_keyframe():
    spec = CodecSpec(mode="black")
    kf = Keyframe.from_euler([0.3, -0.1, 0.2], [0, 0, 0], True)
    d = decode(encode(kf, CAMS, WS, spec).images, CAMS, spec, with_volume=True)
    vol, grid = d.score_volume, d.score_grid
    assert vol.shape == (56, 56, 56) and vol.max() == pytest.approx(1.0)
    peak = grid.centre(np.unravel_index(np.argmax(vol), vol.shape))
    assert np.linalg.norm(peak - kf.position) <= grid.voxel


def test_bad_inputs(views):
    spec = CodecSpec()
    kf = Keyframe.from_euler([0.2, 0.0, 0.2], [0, 0, 0], True)
    with pytest.raises(ValueError, match=r"lies outside the workspace"):
        encode(Keyframe.from_euler([2.0, 0, 0.2], [0, 0, 0], True), CAMS, WS, spec, views.rgb)
    with pytest.raises(ValueError, match=r"needs the rendered views"):
        encode(kf, CAMS, WS, spec)
    img = encode(kf, CAMS, WS, spec, views.rgb).images
    with pytest.raises(ValueError, match=r"have shape \(3, 224, 224, 3\), expected \(4, 224, 224, 3\) for views \['front', 'top', 'left', 'right'\]"):
        decode(img[:3], CAMS, spec, views.rgb)
    with pytest.raises(ValueError, match=r"expected \(4, 224, 224, 3\)"):
        decode(img[:, :100], CAMS, spec, views.rgb)
    with pytest.raises(ValueError, match="must be uint8"):
        decode(img.astype(np.float32), CAMS, spec, views.rgb)
    with pytest.raises(ValueError, match="codec mode must be one of"):
        CodecSpec(mode="sepia")
    # a keyframe that projects into the top view's gripper corner (x max, y max) is refused by name
    with pytest.raises(ValueError, match=r"gripper-disc corner of view 'top'"):
        encode(Keyframe.from_euler([0.69, 0.49, 0.2], [0, 0, 0], True), CAMS, WS, spec, views.rgb)


def test_rotation_hotspot_near_border_moves_inward_and_still_decodes(views):
    spec = CodecSpec(mode="black")
    # front view: y = +0.45 is near the right edge; theta_x = 0 points right, out of the image
    kf = Keyframe.from_euler([0.2, 0.45, 0.25], [0.0, 0.3, 0.5], True)
    drawn = encode(kf, CAMS, WS, spec)
    r = np.linalg.norm(drawn.rotation_px[0] - drawn.translation_px[0])
    assert 2 * spec.sigma(224) <= r < spec.rotation_radius(224)
    assert 0 <= drawn.rotation_px[0, 0] <= 224
    d = decode(drawn.images, CAMS, spec)
    assert angle_errors_deg(d.keyframe, kf).max() <= 2.0


def test_sizes_scale_with_resolution():
    spec = CodecSpec(mode="black")
    cams64 = canonical_views(WS, resolution=64)
    kf = Keyframe.from_euler([0.1, 0.1, 0.2], [0.5, -0.4, 2.0], False)
    drawn = encode(kf, cams64, WS, spec)
    r = np.linalg.norm(drawn.rotation_px - drawn.translation_px, axis=1)
    np.testing.assert_allclose(r, 30 * 64 / 224, atol=1e-6)
    d = decode(drawn.images, cams64, spec)
    assert np.linalg.norm(d.keyframe.position - kf.position) <= 0.5 * cams64[0].metres_per_pixel
    assert angle_errors_deg(d.keyframe, kf).max() <= 3.0 and not d.keyframe.gripper_open


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    x=st.floats(-0.25, 0.65), y=st.floats(-0.45, 0.45), z=st.floats(0.0, 0.55),
    ex=st.floats(-3.1, 3.1), ey=st.floats(-1.3, 1.3), ez=st.floats(-3.1, 3.1), grip=st.booleans(),
    mode=st.sampled_from(IMAGE_MODES),
)
def test_property_round_trip(views, x, y, z, ex, ey, ez, grip, mode):
    spec = CodecSpec(mode=mode)
    kf = Keyframe.from_euler([x, y, z], [ex, ey, ez], grip)
    try:
        drawn = encode(kf, CAMS, WS, spec, views.rgb)
    except ValueError as err:
        assert "gripper-disc corner" in str(err)
        return
    d = decode(drawn.images, CAMS, spec, views.rgb)
    assert np.linalg.norm(d.keyframe.position - kf.position) <= 1.5 * MPP
    assert d.keyframe.gripper_open == grip
    if full_radius(drawn, spec):
        assert angle_errors_deg(d.keyframe, kf).max() <= 2.0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), idx=st.integers(0, 10_000))
def test_property_augmentation_keeps_hotspot_on_the_same_cloud_point(seed, idx):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(WS.lo + 0.15, WS.hi - 0.15, (2000, 3)).astype(np.float32)
    cloud = PointCloud(pts, np.zeros((2000, 3), np.uint8))
    i = idx % len(pts)
    kf = Keyframe(pts[i].astype(np.float64), Rotation.random(random_state=seed).as_quat(), True)
    moved_cloud, moved_kf, T = augment(cloud, kf, WS, rng, cameras=CAMS)
    # the target stays on the same physical point, in 3D and in every view's hotspot
    np.testing.assert_allclose(moved_cloud.points[i], moved_kf.position, atol=1e-5)
    drawn = encode(moved_kf, CAMS, WS, CodecSpec(mode="black"))
    for cam, t_px in zip(CAMS, drawn.translation_px):
        np.testing.assert_allclose(cam.project(moved_cloud.points[i : i + 1])[0][0], t_px, atol=1e-3)
    assert WS.contains(moved_kf.position)
    # the rotation moved with the cloud: only about z, within ±90°
    dR = moved_kf.rotation * kf.rotation.inv()
    axis = dR.as_rotvec()
    assert abs(np.degrees(np.linalg.norm(axis))) <= 90 + 1e-6
    if np.linalg.norm(axis) > 1e-6:
        np.testing.assert_allclose(np.abs(axis / np.linalg.norm(axis)), [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(np.abs(T[:3, 3] - (WS.center - T[:3, :3] @ WS.center)) <= 0.1 + 1e-9, True)


def test_augmentation_resamples_instead_of_leaving_the_workspace():
    tight = Workspace((0, 0, 0, 0.05, 0.05, 0.05))
    cloud = PointCloud(np.zeros((1, 3), np.float32), np.zeros((1, 3), np.uint8))
    kf = Keyframe([0.025, 0.025, 0.025], [0, 0, 0, 1], True)
    rng = np.random.default_rng(0)
    for _ in range(20):
        _, moved, _ = augment(cloud, kf, tight, rng, max_translation=(0.02, 0.02, 0.02), max_yaw_deg=10)
        assert tight.contains(moved.position)
    with pytest.raises(ValueError, match="no augmentation within 5 tries"):
        augment(cloud, Keyframe([0.049, 0.049, 0.049], [0, 0, 0, 1], True), tight, rng, max_translation=(1, 1, 1), max_tries=5)
