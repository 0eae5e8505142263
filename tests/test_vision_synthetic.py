"""The synthetic camera itself: seeded, truthful, configurable."""

from __future__ import annotations

import numpy as np
import pytest

from stiffgrip.vision import CameraIntrinsics, look_at
from stiffgrip.vision.silhouette import box_silhouette_offset_px
from stiffgrip.vision.synthetic import (
    Box,
    Clutter,
    Disc,
    ImagingEffects,
    Scene,
    SyntheticCamera,
)
from stiffgrip.vision.synthetic_rig import front_camera, stereo_cameras

SCENE = Scene((Disc("marker", (0.01, 0.0, 0.03), (0, -1, 0), 0.005),), Clutter())


def test_same_seed_same_frame_and_different_seed_different_noise():
    camera = front_camera(ImagingEffects(noise_sigma_dn=3.0, jpeg_quality=80))
    first = camera.render(SCENE, np.random.default_rng(1)).image
    again = camera.render(SCENE, np.random.default_rng(1)).image
    other = camera.render(SCENE, np.random.default_rng(2)).image
    assert np.array_equal(first, again) and not np.array_equal(first, other)


def test_disc_truth_matches_pinhole_geometry_without_distortion():
    intrinsics = CameraIntrinsics.from_fov((640, 480), np.radians(60))
    camera = SyntheticCamera(intrinsics, look_at((0, -0.25, 0), (0, 0, 0)))
    truth = camera.render(Scene((Disc("d", (0, 0, 0), (0, -1, 0), 0.01),)),
                          np.random.default_rng(0)).truth.objects["d"]
    radius_px = intrinsics.fx_px * 0.01 / 0.25
    assert truth.area_px == pytest.approx(np.pi * radius_px**2, rel=1e-3)
    assert np.allclose(truth.centroid_px, intrinsics.principal_point_px, atol=1e-6)
    assert np.allclose(truth.centre_px, truth.centroid_px, atol=1e-6)


def test_distortion_moves_truth_with_the_image():
    camera = front_camera()
    disc = Disc("d", (0.06, 0.0, 0.06), (0, -1, 0), 0.005)
    truth = camera.render(Scene((disc,)), np.random.default_rng(0)).truth.objects["d"]
    ideal = CameraIntrinsics(camera.intrinsics.camera_matrix, np.zeros(5), (640, 480))
    undistorted = ideal.project(np.array(disc.centre_m), camera.camera_from_world)[0]
    distorted = camera.project(np.array(disc.centre_m))[0]
    assert np.allclose(truth.centre_px, distorted, atol=1e-9)
    centre = np.asarray(camera.intrinsics.principal_point_px)
    # Barrel distortion (k1 < 0) pulls the point about a pixel towards the image centre.
    assert np.linalg.norm(distorted - centre) < np.linalg.norm(undistorted - centre) - 1.0


def test_block_silhouette_offset_is_what_the_renderer_draws():
    left, _ = stereo_cameras()
    block = Box("target", (0.3, 0.05, 0.0125), (0.025, 0.025, 0.025))
    truth = left.render(Scene((block,)), np.random.default_rng(0)).truth.objects["target"]
    offset = box_silhouette_offset_px(left.intrinsics, left.camera_from_world, block.centre_m,
                                      block.size_m)
    assert np.allclose(np.subtract(truth.centroid_px, truth.centre_px), offset, atol=1e-9)
    assert np.linalg.norm(offset) > 0.3  # why triangulate_block exists


@pytest.mark.parametrize(
    "kwargs", [{"gain": 0}, {"blur_sigma_px": -1}, {"noise_sigma_dn": -1}, {"jpeg_quality": 0}])
def test_bad_imaging_effects_are_refused(kwargs):
    with pytest.raises(ValueError):
        ImagingEffects(**kwargs)
