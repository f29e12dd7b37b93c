"""The one supervised torch loop of coop: MLP_gap, MLP_acc (behaviour cloning and the rollout loss)
and MLP_urg are all fitted by `fit`; the callers only say what a mini-batch costs.

torch is imported inside the functions, so importing this module costs nothing.

* `mlp_module`: the paper's 2 x 16 tanh network (`HIDDEN`), built right after
  `torch.manual_seed(seed)` with one thread, so a seed gives the same initial weights.
* `fit`: Adam (AdamW with weight decay > 0), mini-batches of shuffled row indices from a torch
  generator seeded with `seed`; `batch_loss(net, rows)` is the loss of a batch of row indices.
  Optional early stopping: with `patience` and a `val_loss(net)`, the weights of the epoch with the
  lowest validation loss are kept and training stops `patience` epochs after it.
* `to_numpy`: the trained module as the numpy `MLP` of the model files.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from coopcli.models.mlp import MLP

HIDDEN = (16, 16)  # the paper's two hidden layers of 16 tanh units


@dataclass(frozen=True)
class LoopConfig:
    """epochs; lr; batch_size [rows]; seed of the initial weights and the batch order; weight_decay
    [-] (0: plain Adam); patience [epochs] of early stopping (None: off)."""

    epochs: int = 150
    lr: float = 3e-3
    batch_size: int = 256
    seed: int = 0
    weight_decay: float = 0.0
    patience: int | None = None

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1 or not self.lr > 0 or self.weight_decay < 0:
            raise ValueError("epochs, batch_size >= 1, lr > 0, weight_decay >= 0")
        if self.patience is not None and self.patience < 1:
            raise ValueError("patience must be >= 1 epoch (or None: no early stopping)")


@dataclass(frozen=True)
class Fitted:
    """net: the trained torch module; epoch_kept: the epoch whose weights it holds; last_loss: mean
    training loss of the last epoch; torch_version."""

    net: object
    epoch_kept: int
    last_loss: float
    torch_version: str


def mlp_module(n_in: int, seed: int, hidden: tuple[int, ...] = HIDDEN, double: bool = False):
    """A torch Sequential n_in -> hidden (tanh) -> 1, initialized from `seed` (float32, or float64)."""
    import torch  # noqa: PLC0415 (training only)

    torch.manual_seed(seed)
    torch.set_num_threads(1)
    layers: list = []
    sizes = (n_in, *hidden, 1)
    for k, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(torch.nn.Linear(a, b))
        if k < len(sizes) - 2:
            layers.append(torch.nn.Tanh())
    net = torch.nn.Sequential(*layers)
    return net.double() if double else net


def fit(net, n_rows: int, batch_loss: Callable, cfg: LoopConfig,
        val_loss: Callable | None = None,
        on_epoch: Callable[[int, int, float], None] | None = None) -> Fitted:
    """Train `net` in place: every epoch the rows 0..n_rows-1 shuffled into batches of
    cfg.batch_size, `batch_loss(net, rows)` (a scalar tensor) minimized; on_epoch(epoch, epochs,
    mean loss). Early stopping as in the module docstring."""
    import torch  # noqa: PLC0415 (training only)

    opt = (torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay) if cfg.weight_decay > 0
           else torch.optim.Adam(net.parameters(), lr=cfg.lr))
    watch = cfg.patience is not None and val_loss is not None
    best, best_ep, best_state = np.inf, cfg.epochs, None
    gen = torch.Generator().manual_seed(cfg.seed)
    mean_loss = float("nan")
    for ep in range(cfg.epochs):
        perm = torch.randperm(n_rows, generator=gen)
        total = 0.0
        for i in range(0, n_rows, cfg.batch_size):
            b = perm[i:i + cfg.batch_size]
            opt.zero_grad()
            loss = batch_loss(net, b)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
        mean_loss = total / n_rows
        if on_epoch:
            on_epoch(ep + 1, cfg.epochs, mean_loss)
        if watch:
            with torch.no_grad():
                vl = float(val_loss(net))
            if vl < best:
                best, best_ep = vl, ep + 1
                best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
            elif ep + 1 - best_ep >= cfg.patience:
                break
    if best_state is not None:
        net.load_state_dict(best_state)
    return Fitted(net, best_ep, mean_loss, torch.__version__)


def to_numpy(module, mean: np.ndarray, std: np.ndarray) -> MLP:
    """The Linear layers of `module` as a numpy MLP (float64) with input normalization (mean, std)."""
    import torch  # noqa: PLC0415

    lin = [m for m in module if isinstance(m, torch.nn.Linear)]
    ws = tuple(m.weight.detach().double().numpy().T.copy() for m in lin)
    bs = tuple(m.bias.detach().double().numpy().copy() for m in lin)
    return MLP(ws, bs, np.asarray(mean, dtype=float), np.asarray(std, dtype=float))


def progress(on_epoch: Callable[[int, int, float], None] | None, done: int,
             total: int) -> Callable[[int, int, float], None] | None:
    """on_epoch of one training pass inside `total` epochs of which `done` are behind."""
    if on_epoch is None:
        return None
    return lambda ep, _n, loss: on_epoch(done + ep, total, loss)
