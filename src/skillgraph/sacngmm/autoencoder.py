"""A small convolutional autoencoder for 64x64 RGB gripper images (SAC-N-GMM's image latent).

Encoder: 4 stride-2 convolutions (64 -> 4 pixels) and a linear layer to ``latent_dim``
(official code: 256), followed by LayerNorm + tanh so the latent the SAC agent sees is
bounded. Decoder: the mirror image with transposed convolutions and a sigmoid. The loss
is the paper's: reconstruction error plus ``latent_l2`` x ||z||^2. Images go in as uint8
(N, 64, 64, 3) numpy arrays; ``encode`` returns float32 latents (N, latent_dim).
Pretrainable from demonstration bags (their gripper images) and trainable online.
Weights save like SAC's: ``torch.save`` of tensors, read with ``weights_only=True``.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from skillgraph.jsonfile import read_json
from skillgraph.rl.replay import NonFiniteError
from skillgraph.rl.sac import CheckpointError
from skillgraph.rl.weights import require_finite

_INSTANCES = itertools.count()


@dataclass
class AEConfig:
    latent_dim: int = 256
    channels: tuple[int, ...] = (32, 64, 128, 256)
    lr: float = 1e-3
    latent_l2: float = 1e-6
    seed: int = 0


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """uint8 (N, 64, 64, 3) -> float (N, 3, 64, 64) in [0, 1]; ValueError on another shape."""
    arr = np.asarray(images)
    if arr.ndim != 4 or arr.shape[1:] != (64, 64, 3) or arr.dtype != np.uint8:
        raise ValueError(f"expected uint8 images (N, 64, 64, 3), got {arr.dtype} {arr.shape}")
    return torch.from_numpy(arr).permute(0, 3, 1, 2).float().div_(255.0)


class ImageAutoencoder(nn.Module):
    def __init__(self, cfg: AEConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg or AEConfig()
        torch.manual_seed(self.cfg.seed)
        ch = self.cfg.channels
        enc: list[nn.Module] = []
        c_in = 3
        for c in ch:
            enc += [nn.Conv2d(c_in, c, 4, stride=2, padding=1), nn.ReLU()]
            c_in = c
        self.encoder = nn.Sequential(*enc, nn.Flatten(), nn.Linear(ch[-1] * 4 * 4, self.cfg.latent_dim),
                                     nn.LayerNorm(self.cfg.latent_dim), nn.Tanh())
        dec: list[nn.Module] = [nn.Linear(self.cfg.latent_dim, ch[-1] * 4 * 4), nn.Unflatten(1, (ch[-1], 4, 4))]
        rev = list(ch[::-1]) + [3]
        for i in range(len(ch)):
            dec.append(nn.ConvTranspose2d(rev[i], rev[i + 1], 4, stride=2, padding=1))
            dec.append(nn.ReLU() if i < len(ch) - 1 else nn.Sigmoid())
        self.decoder = nn.Sequential(*dec)
        self.opt = torch.optim.Adam(self.parameters(), lr=self.cfg.lr, fused=True)
        # (instance, steps) names the encoder's current weights: latents cached under another are stale
        self.instance = next(_INSTANCES)
        self.steps = 0

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.encoder(x)
        return self.decoder(z), z

    @torch.no_grad()
    def encode(self, images: np.ndarray) -> np.ndarray:
        z: np.ndarray = self.encoder(to_tensor(images)).numpy()
        return z

    def loss(self, x: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        recon, z = self(x)
        rec = ((recon - x) ** 2).mean()
        reg = self.cfg.latent_l2 * z.pow(2).sum(dim=1).mean()
        return rec + reg, {"reconstruction": float(rec.detach()), "latent_l2": float(reg.detach())}

    def train_step(self, images: np.ndarray) -> dict[str, float]:
        """One gradient step on a batch of uint8 images; NonFiniteError (no step) on NaN."""
        total, parts = self.loss(to_tensor(images))
        if not torch.isfinite(total):
            raise NonFiniteError(f"autoencoder loss is {float(total.detach())}; not applied")
        self.opt.zero_grad()
        total.backward()  # type: ignore[no-untyped-call]  # torch leaves Tensor.backward unannotated
        self.opt.step()
        self.steps += 1
        return parts

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(p.suffix + ".tmp")
        torch.save({"model": self.state_dict(), "opt": self.opt.state_dict()}, tmp)
        tmp.replace(p)
        p.with_suffix(".json").write_text(json.dumps({"format": "skillgraph-ae", "version": 1,
                                                      "config": asdict(self.cfg)}, indent=1) + "\n")
        return p

    @classmethod
    def load(cls, path: str | Path, expect_latent_dim: int | None = None) -> ImageAutoencoder:
        p = Path(path)
        doc = read_json(p.with_suffix(".json"), "image autoencoder config", CheckpointError)
        try:
            cfg_dict = doc["config"]
            cfg_dict["channels"] = tuple(cfg_dict["channels"])
            cfg = AEConfig(**cfg_dict)
        except (ValueError, KeyError, TypeError) as exc:
            raise CheckpointError(f"autoencoder {p}: cannot read its config: {exc}") from exc
        if expect_latent_dim is not None and cfg.latent_dim != expect_latent_dim:
            raise CheckpointError(f"autoencoder {p}: latent_dim is {cfg.latent_dim}, "
                                  f"this agent needs {expect_latent_dim}")
        model = cls(cfg)
        try:
            blob = torch.load(p, weights_only=True)
            require_finite(blob["model"], f"autoencoder {p}")
            model.load_state_dict(blob["model"])
            model.opt.load_state_dict(blob["opt"])
        except CheckpointError:
            raise
        except Exception as exc:  # noqa: BLE001 - a corrupt or mismatched file is reported by name
            raise CheckpointError(f"autoencoder {p}: cannot load: {exc}") from exc
        return model
