"""The gripper-image autoencoder reconstructs the scene's images and saves safely."""

from __future__ import annotations

import numpy as np
import pytest

from skillgraph.rl.replay import NonFiniteError
from skillgraph.rl.sac import CheckpointError
from skillgraph.sacngmm.autoencoder import AEConfig, ImageAutoencoder


@pytest.fixture(scope="module")
def images(world):
    """Gripper images from a short sweep over the desk (the real input distribution)."""
    from sim_bridge.robot.panda import DOWN_QUAT_XYZW
    from sim_bridge.tabletop.world import SceneState

    world.reset([0.34, -0.15, 0.24], DOWN_QUAT_XYZW, scene=SceneState())
    out = []
    for i in range(48):
        world.step([0.34 + 0.1 * np.sin(i / 8), -0.15 + 0.3 * i / 48, 0.2], DOWN_QUAT_XYZW, 0.0)
        out.append(world.gripper_image())
    return np.stack(out)


@pytest.mark.slow  # trains for tens of seconds
def test_reconstruction_improves_well_beyond_the_mean_image(images):
    ae = ImageAutoencoder(AEConfig(latent_dim=32, channels=(16, 32, 32, 64), lr=3e-3))
    x = images.astype(np.float32) / 255.0
    baseline = float(((x - x.mean(axis=0)) ** 2).mean())  # predicting the mean image
    first = ae.train_step(images)["reconstruction"]
    for _ in range(150):
        last = ae.train_step(images)["reconstruction"]
    assert last < 0.5 * baseline, (first, last, baseline)
    z = ae.encode(images[:5])
    assert z.shape == (5, 32) and np.all(np.abs(z) <= 1.0)


@pytest.mark.slow  # trains the autoencoder
def test_save_load_and_mismatch(tmp_path, images):
    ae = ImageAutoencoder(AEConfig(latent_dim=16, channels=(8, 8, 8, 8)))
    ae.train_step(images[:8])
    path = ae.save(tmp_path / "ae.pt")
    back = ImageAutoencoder.load(path, expect_latent_dim=16)
    np.testing.assert_array_equal(ae.encode(images[:3]), back.encode(images[:3]))
    with pytest.raises(CheckpointError, match="latent_dim is 16, this agent needs 256"):
        ImageAutoencoder.load(path, expect_latent_dim=256)


def test_bad_images_are_refused():
    ae = ImageAutoencoder(AEConfig(latent_dim=8, channels=(8, 8, 8, 8)))
    with pytest.raises(ValueError, match="uint8"):
        ae.encode(np.zeros((2, 64, 64, 3), np.float32))
    with pytest.raises(ValueError, match="64, 64, 3"):
        ae.train_step(np.zeros((2, 32, 32, 3), np.uint8))
    import torch

    with torch.no_grad():
        next(ae.parameters()).fill_(float("nan"))
    with pytest.raises(NonFiniteError):
        ae.train_step(np.zeros((2, 64, 64, 3), np.uint8))


def test_frozen_encoder_latents_are_cached_and_refreshed(images):
    """The replay's latent cache equals encoding afresh; a rewritten slot and a trained
    encoder are re-encoded, not served stale."""
    from skillgraph.sacngmm.agent import ImageReplay

    ae = ImageAutoencoder(AEConfig(latent_dim=8, channels=(8, 8, 8, 8)))
    replay = ImageReplay(16, low_dim=3, act_dim=2)
    for i in range(16):
        replay.add(np.zeros(3), images[i], np.zeros(2), 0.0, np.zeros(3), images[i + 1], False, False)
    idx = np.array([0, 5, 5, 15])
    z, z_next = replay.cached_latents(idx, ae)
    np.testing.assert_allclose(z, ae.encode(images[idx]), atol=1e-5)
    np.testing.assert_allclose(z_next, ae.encode(images[idx + 1]), atol=1e-5)
    replay.flat.pos = 5  # the ring buffer comes round to slot 5 again
    replay.add(np.zeros(3), images[40], np.zeros(2), 0.0, np.zeros(3), images[41], False, False)
    z, _ = replay.cached_latents(idx, ae)
    np.testing.assert_allclose(z[1], ae.encode(images[40:41])[0], atol=1e-5)
    np.testing.assert_allclose(z[0], ae.encode(images[0:1])[0], atol=1e-5)
    ae.train_step(images[:8])
    z, _ = replay.cached_latents(idx, ae)
    np.testing.assert_allclose(z[0], ae.encode(images[0:1])[0], atol=1e-5)
    other = ImageAutoencoder(AEConfig(latent_dim=8, channels=(8, 8, 8, 8), seed=1))
    z, _ = replay.cached_latents(idx, other)
    np.testing.assert_allclose(z[3], other.encode(images[15:16])[0], atol=1e-5)
