"""What one SAC-Q update reports: its two losses, and per intention the policy's entropy and
the mean Q of the taken actions, turned into floats only when first read."""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import torch


class UpdateStats(Mapping[str, float]):
    """A read-only ``{name: float}`` of ``critic_loss``, ``actor_loss``, ``entropy_<intention>``
    and ``q_<intention>``. The trainer reads one update in about fifteen (the last before an
    episode's log line), so the per-intention means and the tensor-to-float conversion wait
    for the first read; the tensors held are detached."""

    def __init__(self, intentions: tuple[str, ...], critic_loss: torch.Tensor, actor_loss: torch.Tensor,
                 pi: torch.Tensor, logp: torch.Tensor, q_taken: torch.Tensor, maskf: torch.Tensor,
                 n_valid: torch.Tensor) -> None:
        self._intentions = intentions
        self._tensors: tuple[torch.Tensor, ...] = (critic_loss.detach(), actor_loss.detach(), pi.detach(),
                                                    logp.detach(), q_taken.detach(), maskf, n_valid)
        self._values: dict[str, float] | None = None

    def _read(self) -> dict[str, float]:
        if self._values is None:
            critic_loss, actor_loss, pi, logp, q_taken, maskf, n_valid = self._tensors
            with torch.no_grad():
                entropy = -(pi * logp).sum(-1)  # (B, N, K)
                ent = (entropy * maskf).sum((0, 1)) / n_valid
                qm = (q_taken * maskf).sum((0, 1)) / n_valid
                # One conversion for every statistic: a float() per value was 2K + 2 tensor reads.
                stats = torch.cat([torch.stack([critic_loss, actor_loss]), ent, qm]).tolist()
            k = len(self._intentions)
            values = {"critic_loss": stats[0], "actor_loss": stats[1]}
            for i, name in enumerate(self._intentions):
                values[f"entropy_{name}"] = stats[2 + i]
                values[f"q_{name}"] = stats[2 + k + i]
            self._values, self._tensors = values, ()
        return self._values

    def __getitem__(self, key: str) -> float:
        return self._read()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._read())

    def __len__(self) -> int:
        return len(self._read())

    def __repr__(self) -> str:
        return f"UpdateStats({self._read()!r})"
