"""Retrace targets (Munos et al. 2016) for SAC-Q's critic, vectorised over batch x intentions.

For a window of N steps starting at i (one stored trajectory, never crossing its end):

    Q_ret(s_i, a_i) = Q(s_i, a_i) + sum_{j=i}^{i+N-1} gamma^{j-i} (prod_{k=i+1}^{j} c_k) delta_j
    delta_j = r_j + gamma (1 - done_j) E_pi Q(s_{j+1}, .) - Q(s_j, a_j)
    c_k = lambda min(1, pi(a_k|s_k) / b(a_k|s_k))

This is the ORIGINAL delta, with E_pi Q at the next state s_{j+1}; the SAC-X paper's
Eq. 13 writes E_pi Q(s_i, .) by mistake (the assembly report, section 5.1). A terminal
step stops bootstrapping and cuts the trace (nothing of the episode follows it); a window
that ends without termination (its length, or the episode's truncation) bootstraps from
E_pi Q at its last next-state, because the delta of its last step does.

The sum telescopes into the backward recursion used here, which gives the target of EVERY
position of the window at once (position j uses the part of the window from j on):

    Q_ret_j = r_j + gamma (1 - done_j) [E_pi Q(s_{j+1}, .) + c_{j+1} (Q_ret_{j+1} - Q(s_{j+1}, a_{j+1}))]

with the bracket's second term absent after the window's last valid step. The only
Python loop runs over the N time steps of the window (N = 8 by default), never over the
batch or the intentions.
"""

from __future__ import annotations

import numpy as np
import torch


def _check_shapes(q_taken: torch.Tensor, v_next: torch.Tensor, rewards: torch.Tensor, pi_taken: torch.Tensor,
                  b_taken: torch.Tensor, terminated: torch.Tensor, mask: torch.Tensor) -> None:
    if q_taken.ndim != 3:
        raise ValueError(f"q_taken must be (batch, n_steps, intentions), got shape {tuple(q_taken.shape)}")
    shape = q_taken.shape
    for name, t in (("v_next", v_next), ("rewards", rewards), ("pi_taken", pi_taken)):
        if t.shape != shape:
            raise ValueError(f"{name} has shape {tuple(t.shape)}, expected {tuple(shape)} like q_taken")
    for name, t in (("b_taken", b_taken), ("terminated", terminated), ("mask", mask)):
        if t.shape != shape[:2]:
            raise ValueError(f"{name} has shape {tuple(t.shape)}, expected {tuple(shape[:2])} (batch, n_steps)")


def retrace_targets(q_taken: torch.Tensor, v_next: torch.Tensor, rewards: torch.Tensor, pi_taken: torch.Tensor,
                    b_taken: torch.Tensor, terminated: torch.Tensor, mask: torch.Tensor, gamma: float,
                    lam: float) -> torch.Tensor:
    """Retrace targets for every position of every window, for every intention.

    Shapes: ``q_taken`` Q_target(s_j, a_j), ``v_next`` E_pi Q_target(s_{j+1}, .),
    ``rewards`` r_j and ``pi_taken`` pi(a_j|s_j) (each intention's own policy) are
    (B, N, K); ``b_taken`` (behaviour probability of a_j), ``terminated`` and ``mask``
    (step j is part of the window) are (B, N) and shared by the K intentions. Returns
    (B, N, K); entries where ``mask`` is False are meaningless and must be masked out
    of the loss. Inputs should carry no gradient (call under ``torch.no_grad``).
    """
    _check_shapes(q_taken, v_next, rewards, pi_taken, b_taken, terminated, mask)
    n = q_taken.shape[1]
    # Truncated importance weights; masked steps get weight 0 so the trace stops at the
    # window's end (the bracket's second term vanishes after the last valid step).
    ratio = pi_taken / b_taken.unsqueeze(-1)
    c = lam * torch.clamp(ratio, max=1.0) * mask.unsqueeze(-1).to(q_taken.dtype)
    discount = gamma * (1.0 - terminated.to(q_taken.dtype)).unsqueeze(-1)
    targets = torch.empty_like(q_taken)
    carry = torch.zeros_like(q_taken[:, 0])  # c_{j+1} (Q_ret_{j+1} - Q_{j+1})
    for j in range(n - 1, -1, -1):
        targets[:, j] = rewards[:, j] + discount[:, j] * (v_next[:, j] + carry)
        carry = c[:, j] * (targets[:, j] - q_taken[:, j])
    return targets


def retrace_targets_affine(q_taken: torch.Tensor, v_next: torch.Tensor, rewards: torch.Tensor,
                           pi_taken: torch.Tensor, b_taken: torch.Tensor, terminated: torch.Tensor,
                           mask: torch.Tensor, gamma: float, lam: float) -> torch.Tensor:
    """``retrace_targets`` with the recursion rewritten as the affine scan
    Q_ret_j = a_j + g_j Q_ret_{j+1}, g_j = gamma_j c_{j+1} and
    a_j = r_j + gamma_j (E_pi Q(s_{j+1}, .) - c_{j+1} Q(s_{j+1}, a_{j+1})): every
    coefficient in a few whole-window ops in ``q_taken``'s dtype (rewards and behaviour
    probabilities are cast, so nothing runs in float64), the traces only at the positions
    1..N-1 that read them, then one in-place multiply-add per step. Equal to the loop up
    to float rounding (1e-6 relative); same shapes and contract as ``retrace_targets``."""
    _check_shapes(q_taken, v_next, rewards, pi_taken, b_taken, terminated, mask)
    dtype = q_taken.dtype
    c = pi_taken[:, 1:] / b_taken[:, 1:, None].to(dtype)
    c = c.clamp_(max=1.0).mul_(mask[:, 1:, None].to(dtype)).mul_(lam)
    discount = (~terminated).unsqueeze(-1).to(dtype).mul_(gamma)
    targets = torch.addcmul(rewards.to(dtype), discount, v_next)  # a_j, then Q_ret_j in place
    g = c.mul_(discount[:, :-1])  # (B, N-1, K): nothing follows the window's last step
    targets[:, :-1].addcmul_(g, q_taken[:, 1:], value=-1.0)
    for j in range(q_taken.shape[1] - 2, -1, -1):
        targets[:, j].addcmul_(g[:, j], targets[:, j + 1])
    return targets


def retrace_window_numpy(q_taken: np.ndarray, v_next: np.ndarray, rewards: np.ndarray, pi_taken: np.ndarray,
                         b_taken: np.ndarray, terminated: np.ndarray, gamma: float, lam: float, i: int = 0) -> float:
    """Reference: Q_ret(s_i, a_i) of one intention by the explicit sum, for tests.

    1-D arrays over the steps of one window (all of them valid); the sum runs from ``i``
    to the window's end, or to the first terminal step, whichever comes first.
    """
    total = float(q_taken[i])
    trace = 1.0
    for j in range(i, len(q_taken)):
        if j > i:
            trace *= lam * min(1.0, float(pi_taken[j]) / float(b_taken[j]))
        boot = 0.0 if terminated[j] else gamma * float(v_next[j])
        delta = float(rewards[j]) + boot - float(q_taken[j])
        total += gamma ** (j - i) * trace * delta
        if terminated[j]:
            break  # nothing of this episode follows a terminal step
    return total
