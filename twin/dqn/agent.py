"""The DQN learner: online and target networks, Adam, TD targets.

Options beyond the paper: Double DQN targets, Huber loss, gradient clipping.

The network is tiny (10 -> 5 -> 3), so a gradient step costs framework
overhead, not FLOPs. Measured here (one thread, batch 32): autograd +
``torch.optim.Adam`` take ~450 us a step, ``fused=True`` Adam ~335 us, and the
hand-written backward pass and Adam update below (plain torch tensor ops, no
autograd graph) ~145 us. :meth:`DQNAgent.train_step` is that fast path;
:meth:`DQNAgent.train_step_autograd` is the textbook version, kept as the
reference it is tested against (same losses and weights to 1e-12).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from twin.config import DQNConfig
from twin.dqn.network import QNetwork

__all__ = ["DQNAgent"]

_B1, _B2, _EPS = 0.9, 0.999, 1e-8  # Adam's defaults (Kingma & Ba 2015), as torch.optim.Adam


def _linears(net: QNetwork) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    layers = [m for m in net.net if isinstance(m, torch.nn.Linear)]
    return [m.weight for m in layers], [m.bias for m in layers]


class DQNAgent:
    def __init__(self, cfg: DQNConfig, obs_dim: int, n_actions: int) -> None:
        self.cfg, self.n_actions = cfg, n_actions
        self.online = QNetwork(obs_dim, cfg.hidden, n_actions).double()
        self.target = QNetwork(obs_dim, cfg.hidden, n_actions).double()
        self.target.load_state_dict(self.online.state_dict())
        self.params = list(self.online.parameters())  # W0, b0, W1, b1, ...
        self._w, self._b = _linears(self.online)
        self._tw, self._tb = _linears(self.target)
        self.adam_m = [torch.zeros_like(p) for p in self.params]
        self.adam_v = [torch.zeros_like(p) for p in self.params]
        self.train_steps = 0
        self._rows = torch.arange(cfg.batch_size)

    # -- acting ---------------------------------------------------------------
    def greedy(self, obs: np.ndarray) -> int:
        """argmax_a Q(obs, a) for one normalised observation (obs_dim,)."""
        with torch.no_grad():
            return int(self.online(torch.from_numpy(obs)).argmax())

    # -- learning -------------------------------------------------------------
    def _targets(self, next_obs: torch.Tensor, rewards: torch.Tensor) -> torch.Tensor:
        """y = r + gamma^n Q_target(s', a*) (n = ``dqn.n_step``; r is then the discounted sum
        of n rewards and s' the state n steps on). Episodes end on a time limit (the end of
        the day), not in a terminal state, so every target bootstraps."""
        if self.cfg.double_dqn:
            best = self.online(next_obs).argmax(1, keepdim=True)
            q_next = self.target(next_obs).gather(1, best).squeeze(1)
        else:
            x = next_obs
            for w, b in zip(self._tw[:-1], self._tb[:-1]):
                x = torch.addmm(b, x, w.t()).clamp_min_(0.0)
            q_next = torch.addmm(self._tb[-1], x, self._tw[-1].t()).amax(1)
        return rewards + self.cfg.gamma ** self.cfg.n_step * q_next  # n-step returns bootstrap after n steps

    @torch.no_grad()
    def train_step(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                   next_obs: np.ndarray) -> float:
        """One gradient step on a normalised minibatch (B, obs_dim); returns the loss."""
        cfg = self.cfg
        x = torch.from_numpy(obs)
        a = torch.from_numpy(actions)
        rows = self._rows if len(a) == len(self._rows) else torch.arange(len(a))
        # forward, keeping what the backward pass needs
        inputs, masks = [x], []
        for w, b in zip(self._w[:-1], self._b[:-1]):
            z = torch.addmm(b, x, w.t())
            mask = z > 0
            x = z * mask
            inputs.append(x)
            masks.append(mask)
        q_all = torch.addmm(self._b[-1], x, self._w[-1].t())
        y = self._targets(torch.from_numpy(next_obs), torch.from_numpy(rewards))
        diff = q_all[rows, a] - y
        n = len(a)
        if cfg.huber:  # smooth L1, beta = 1
            absd = diff.abs()
            loss = torch.where(absd < 1.0, 0.5 * diff * diff, absd - 0.5).mean()
            d_q = diff.clamp(-1.0, 1.0) / n
        else:
            loss = (diff * diff).mean()
            d_q = diff * (2.0 / n)
        # backward
        g = torch.zeros_like(q_all)
        g[rows, a] = d_q
        grads: list[torch.Tensor] = [None] * len(self.params)  # type: ignore[list-item]
        for i in range(len(self._w) - 1, -1, -1):
            grads[2 * i] = g.t().mm(inputs[i])
            grads[2 * i + 1] = g.sum(0)
            if i > 0:
                g = g.mm(self._w[i]) * masks[i - 1]
        if cfg.grad_clip > 0:
            norm = torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(t) for t in grads]))
            scale = cfg.grad_clip / (norm + 1e-6)
            if scale < 1.0:
                torch._foreach_mul_(grads, scale)
        self._adam(grads)
        return self._after_step(loss)

    def _adam(self, grads: list[torch.Tensor]) -> None:
        t = self.train_steps + 1
        m, v = self.adam_m, self.adam_v
        torch._foreach_mul_(m, _B1)
        torch._foreach_add_(m, grads, alpha=1.0 - _B1)
        torch._foreach_mul_(v, _B2)
        torch._foreach_addcmul_(v, grads, grads, value=1.0 - _B2)
        denom = torch._foreach_sqrt(v)
        torch._foreach_div_(denom, (1.0 - _B2**t) ** 0.5)
        torch._foreach_add_(denom, _EPS)
        torch._foreach_addcdiv_(self.params, m, denom, value=-self.cfg.lr / (1.0 - _B1**t))

    def _after_step(self, loss: torch.Tensor) -> float:
        self.train_steps += 1
        if self.train_steps % self.cfg.target_sync == 0:
            self.target.load_state_dict(self.online.state_dict())
        return loss.item()

    def train_step_autograd(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                            next_obs: np.ndarray, optimizer: torch.optim.Optimizer) -> float:
        """The textbook step: autograd and a ``torch.optim.Adam`` over ``self.params``."""
        cfg = self.cfg
        a = torch.from_numpy(actions)
        q = self.online(torch.from_numpy(obs)).gather(1, a.unsqueeze(1)).squeeze(1)
        with torch.no_grad():
            y = self._targets(torch.from_numpy(next_obs), torch.from_numpy(rewards))
        loss = F.smooth_l1_loss(q, y) if cfg.huber else F.mse_loss(q, y)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.params, cfg.grad_clip)
        optimizer.step()
        return self._after_step(loss.detach())

    # -- state ----------------------------------------------------------------
    def state(self) -> dict:
        return {"online": self.online.state_dict(), "target": self.target.state_dict(),
                "adam_m": [t.clone() for t in self.adam_m], "adam_v": [t.clone() for t in self.adam_v],
                "train_steps": self.train_steps}

    def load(self, state: dict) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        for dst, src in zip(self.adam_m, state["adam_m"]):
            dst.copy_(src)
        for dst, src in zip(self.adam_v, state["adam_v"]):
            dst.copy_(src)
        self.train_steps = int(state["train_steps"])
