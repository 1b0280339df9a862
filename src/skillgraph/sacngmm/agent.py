"""SAC-N-GMM's agent: one skill-conditioned SAC over (EE pose, image latent, skill vector).

The observation of the refinement environment (``sim_bridge.tabletop.refine_env``) is a dict;
``features`` turns it into the SAC input: EE pose (7) + the autoencoder's latent of the
gripper image + the skill's conditioning vector — its initial GMM parameters (as the
official code does, ``conditioning="params"``) or a one-hot (``"onehot"``). The replay
keeps raw images (uint8) so latents are recomputed with the current encoder at update
time; the autoencoder trains on its own reconstruction loss and SAC sees detached
latents. With a frozen encoder (``ae_updates_every=0``) a transition's latents never
change, so each is encoded once, on first sampling, and kept beside the images.
Hyperparameters live in ``SACNGMMConfig`` and are saved with every checkpoint.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from skillgraph.jsonfile import read_json
from skillgraph.rl.replay import Batch, NonFiniteError, ReplayBuffer
from skillgraph.rl.sac import SAC, CheckpointError, SACConfig
from skillgraph.sacngmm.autoencoder import AEConfig, ImageAutoencoder

if TYPE_CHECKING:
    from skillgraph.skills.skill import Skill

IMAGE_SHAPE = (64, 64, 3)


@dataclass
class SACNGMMConfig:
    latent_dim: int = 256  # official: 256
    ae_channels: tuple[int, ...] = (32, 64, 128, 256)
    conditioning: str = "params"  # "params" (official) or "onehot"
    hidden: tuple[int, ...] = (1024, 1024)
    gamma: float = 0.99
    lr: float = 3e-5
    lr_actor: float | None = None  # default: lr
    action_l2: float = 0.0  # see SACConfig.action_l2
    alpha: float = 0.002
    autotune: bool = False
    tau: float = 0.005
    batch_size: int = 32
    buffer_size: int = 50_000
    learning_starts: int = 256  # macro-steps of random actions before updates
    updates_per_step: int = 1
    ae_updates_every: int = 1
    # Residual start (not in the paper): the actor begins at the zero delta with std e^-4
    # and the warm-up decisions come from it, so SSP starts from the raw skills' success
    # instead of from uniformly random deltas. The skills are that sensitive: measured over
    # 20 SSP episodes, per-entry action noise of std 0.02 keeps 95 % success, 0.05 keeps
    # 70 %, 0.135 (e^-2) 15 %; uniform random deltas ~12 %.
    residual_init: bool = False
    seed: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


PARAMS_BOUND = 5.0  # the conditioning vector's box (priors, means in m, quaternions)


def conditioning_vectors(skills: Mapping[str, Skill]) -> dict[str, np.ndarray]:
    """Each skill's initial GMM parameters, zero-padded to one length and clipped to the box."""
    raw = {sid: s.conditioning_vector().astype(np.float32) for sid, s in skills.items()}
    n = max(v.size for v in raw.values())
    out: dict[str, np.ndarray] = {}
    for sid, v in raw.items():
        padded = np.zeros(n, np.float32)
        padded[: v.size] = np.clip(v, -PARAMS_BOUND, PARAMS_BOUND)
        out[sid] = padded
    return out


def observation(skill_id: str, ee_position: npt.ArrayLike, ee_quat_xyzw: npt.ArrayLike, image: np.ndarray,
                cond: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The refinement observation, built the same way in the env and on the graph."""
    return {"ee_pose": pose_vector(ee_position, ee_quat_xyzw), "gripper_image": image, "skill": one_hot(skill_id),
            "skill_params": cond[skill_id].copy()}


def one_hot(skill_id: str) -> np.ndarray:
    """The skill's one-hot over its scene's skills (float32)."""
    from skillgraph.skill_ids import one_hot_index

    index, n = one_hot_index(skill_id)
    code = np.zeros(n, np.float32)
    code[index] = 1.0
    return code


def pose_vector(ee_position: npt.ArrayLike, ee_quat_xyzw: npt.ArrayLike) -> np.ndarray:
    """The observation's pose: position and quaternion xyzw, clipped to the box (float32)."""
    pose: np.ndarray = np.clip(np.concatenate([ee_position, ee_quat_xyzw]), -2.0, 2.0).astype(np.float32)
    return pose


def demo_images(paths: Sequence[str | Path]) -> np.ndarray:
    """Every gripper-camera frame of the demonstration bags under ``paths`` (N, 64, 64, 3) uint8."""
    from skillgraph.bags.demo import read_demo
    from skillgraph.sacngmm.rollout_bag import find_bags

    frames = [d.images for d in map(read_demo, find_bags(paths)) if d.images is not None]
    if not frames:
        raise ValueError(f"no gripper images in the demonstration bags under {', '.join(map(str, paths))} "
                         f"(record some with: skillgraph-demos --skill all --images --out DIR)")
    return np.concatenate(frames)


def _with_latents(low: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The SAC input: the image-free part followed by the image latent, float32 (N, low + latent)."""
    return np.concatenate([np.atleast_2d(low), z], axis=1).astype(np.float32)


class ImageReplay:
    """Flat low-dimensional observations in a ReplayBuffer, images beside them (uint8)."""

    def __init__(self, capacity: int, low_dim: int, act_dim: int) -> None:
        self.flat = ReplayBuffer(capacity, low_dim, act_dim)
        self.images = np.zeros((capacity,) + IMAGE_SHAPE, np.uint8)
        self.next_images = np.zeros((capacity,) + IMAGE_SHAPE, np.uint8)
        self._latents: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # z, next z, valid
        self._latents_key: tuple[int, int] | None = None  # the encoder's (instance, steps)

    def __len__(self) -> int:
        return len(self.flat)

    def add(self, low: npt.ArrayLike, image: npt.ArrayLike, action: npt.ArrayLike, reward: float,
            next_low: npt.ArrayLike, next_image: npt.ArrayLike, terminated: bool, truncated: bool) -> None:
        i = self.flat.pos
        self.flat.add(low, action, reward, next_low, terminated, truncated)  # validates (NaN/inf)
        self.images[i] = image
        self.next_images[i] = next_image
        if self._latents is not None:
            self._latents[2][i] = False  # a new transition in this slot: its latents are not known yet

    def cached_latents(self, idx: np.ndarray, ae: ImageAutoencoder) -> tuple[np.ndarray, np.ndarray]:
        """Latents of the images (and next images) at ``idx`` under ``ae``, encoding only the
        slots not seen before; the cache starts over when ``ae`` is another or has trained since."""
        key = (ae.instance, ae.steps)
        if self._latents is None or self._latents_key != key:
            n, d = len(self.images), ae.cfg.latent_dim
            self._latents = (np.zeros((n, d), np.float32), np.zeros((n, d), np.float32), np.zeros(n, bool))
            self._latents_key = key
        z, z_next, valid = self._latents
        missing = np.unique(idx[~valid[idx]])
        if missing.size:
            z[missing] = ae.encode(self.images[missing])
            z_next[missing] = ae.encode(self.next_images[missing])
            valid[missing] = True
        return z[idx], z_next[idx]

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        idx = rng.integers(0, len(self.flat), size=n)
        f = self.flat
        return idx, (f.obs[idx], f.actions[idx], f.rewards[idx], f.next_obs[idx], f.terminated[idx],
                     f.truncated[idx], self.images[idx], self.next_images[idx])


class SACNGMMAgent:
    def __init__(self, cfg: SACNGMMConfig, cond_dim: int, act_dim: int) -> None:
        if cfg.conditioning not in ("params", "onehot"):
            raise ValueError(f"conditioning must be 'params' or 'onehot', got {cfg.conditioning!r}")
        self.cfg = cfg
        self.cond_dim = cond_dim
        self.act_dim = act_dim
        self.low_dim = 7 + cond_dim
        self.ae = ImageAutoencoder(AEConfig(latent_dim=cfg.latent_dim, channels=tuple(cfg.ae_channels), seed=cfg.seed))
        self.sac = SAC(SACConfig(obs_dim=self.low_dim + cfg.latent_dim, act_dim=act_dim, hidden=cfg.hidden,
                                 gamma=cfg.gamma, lr_actor=cfg.lr_actor or cfg.lr, lr_critic=cfg.lr, tau=cfg.tau,
                                 alpha=cfg.alpha,
                                 autotune=cfg.autotune, batch_size=cfg.batch_size, seed=cfg.seed,
                                 init_log_std=-4.0 if cfg.residual_init else None, action_l2=cfg.action_l2))
        self.rng = np.random.default_rng(cfg.seed)

    def low(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """EE pose + conditioning vector (the part of the observation without the image)."""
        cond = obs["skill_params"] if self.cfg.conditioning == "params" else obs["skill"]
        return np.concatenate([obs["ee_pose"], cond], axis=-1).astype(np.float32)

    def features(self, low: np.ndarray, images: np.ndarray) -> np.ndarray:
        return _with_latents(low, self.ae.encode(images))

    def act(self, obs: Mapping[str, np.ndarray], deterministic: bool = False) -> np.ndarray:
        feats = self.features(self.low(obs), obs["gripper_image"][None])
        a = self.sac.act(feats[0], deterministic)
        if not np.all(np.isfinite(a)):
            raise NonFiniteError("policy produced NaN/inf")
        return a

    def act_batch(self, obs: Mapping[str, np.ndarray], deterministic: bool = False) -> np.ndarray:
        """Actions for a batch of observations (a vector env's stacked dict)."""
        a = self.sac.act(self.features(self.low(obs), obs["gripper_image"]), deterministic)
        if not np.all(np.isfinite(a)):
            raise NonFiniteError("policy produced NaN/inf")
        return a

    def update(self, replay: ImageReplay) -> dict[str, float]:
        idx, (low, act, rew, next_low, term, trunc, img, next_img) = replay.sample(self.cfg.batch_size, self.rng)
        if self.cfg.ae_updates_every == 0:  # frozen encoder: each transition encoded once
            z, z_next = replay.cached_latents(idx, self.ae)
            batch = Batch(_with_latents(low, z), act, rew, _with_latents(next_low, z_next), term, trunc)
        else:
            batch = Batch(self.features(low, img), act, rew, self.features(next_low, next_img), term, trunc)
        out = self.sac.update(batch)
        # ae_updates_every == 0: the encoder stays as pretrained (frozen), SAC-only updates.
        if self.cfg.ae_updates_every and self.sac.updates % self.cfg.ae_updates_every == 0:
            out.update({f"ae_{k}": v for k, v in self.ae.train_step(img).items()})
        return out

    def pretrain_ae(self, images: np.ndarray, steps: int, progress: bool = False) -> list[float]:
        """Train the autoencoder alone on ``images`` (e.g. the demonstrations' gripper frames)
        for ``steps`` minibatches of ``batch_size``; returns the reconstruction losses."""
        from tqdm import tqdm

        if len(images) == 0:
            raise ValueError("no images to pretrain the autoencoder on")
        losses = []
        for _ in tqdm(range(steps), desc="AE pretrain", unit="step", disable=not progress):
            idx = self.rng.integers(0, len(images), size=self.cfg.batch_size)
            losses.append(self.ae.train_step(images[idx])["reconstruction"])
        return losses

    def save(self, folder: str | Path, meta: dict[str, Any] | None = None) -> Path:
        d = Path(folder)
        d.mkdir(parents=True, exist_ok=True)
        self.sac.save(d / "sac.pt")
        self.ae.save(d / "ae.pt")
        (d / "agent.json").write_text(json.dumps({"format": "skillgraph-sac-n-gmm", "version": 1,
                                                  "config": asdict(self.cfg), "cond_dim": self.cond_dim,
                                                  "act_dim": self.act_dim, **(meta or {})}, indent=1) + "\n")
        return d

    @classmethod
    def load(cls, folder: str | Path, cond_dim: int | None = None, act_dim: int | None = None) -> SACNGMMAgent:
        d = Path(folder)
        # NaN allowed: ``meta`` is free-form provenance, written by json.dumps
        doc = read_json(d / "agent.json", "SAC-N-GMM agent config", CheckpointError, allow_constants=True)
        try:
            cfg_dict = doc["config"]
            cfg_dict["hidden"] = tuple(cfg_dict["hidden"])
            cfg_dict["ae_channels"] = tuple(cfg_dict["ae_channels"])
            cfg = SACNGMMConfig(**cfg_dict)
            dims = {"cond_dim": int(doc["cond_dim"]), "act_dim": int(doc["act_dim"])}
        except (ValueError, KeyError, TypeError) as exc:
            raise CheckpointError(f"SAC-N-GMM checkpoint {d}: cannot read agent.json: {exc}") from exc
        for name, want in (("cond_dim", cond_dim), ("act_dim", act_dim)):
            if want is not None and dims[name] != want:
                raise CheckpointError(f"SAC-N-GMM checkpoint {d}: {name} is {dims[name]}, the environment needs {want}")
        agent = cls(cfg, dims["cond_dim"], dims["act_dim"])
        agent.sac = SAC.load(d / "sac.pt", expect=agent.sac.cfg)
        agent.ae = ImageAutoencoder.load(d / "ae.pt", expect_latent_dim=cfg.latent_dim)
        return agent

