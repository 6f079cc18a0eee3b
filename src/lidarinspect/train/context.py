"""Fit a context stage (:mod:`lidarinspect.models.context`) to a network's output on labelled scenes.

The scenes must be ones the network was not trained on: its output on its own training scenes is
more confident and more often right than on new ones, and a stage fitted there would learn to
trust it too much. ``lidarinspect train-context`` simulates or reads them, runs the network
(``segment``'s fused evidence, without the dropper refinement) and calls :func:`fit_context`.

Shapes: each scene is (features (n, F) float32, labels (n,) int in 0..K-1 or 255 = ignored).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np
import torch

from ..core.errors import ParameterError
from ..core.schema import IGNORE
from ..models.context import ContextNet

__all__ = ["fit_context"]


def fit_context(scenes: Sequence[tuple[np.ndarray, np.ndarray]], num_classes: int, hidden: int = 256,
                epochs: int = 6, lr: float = 2e-3, batch_size: int = 1024, seed: int = 0,
                progress: Callable[[int, float], None] | None = None,
                class_weights: Sequence[float] | None = None) -> tuple[ContextNet, dict[str, float]]:
    """Train a :class:`ContextNet` with cross-entropy (one-cycle Adam) on every labelled point of
    ``scenes``. Returns the net (eval mode) and {"points", "seconds", "first_loss", "last_loss"}
    (mean loss of the first and last epoch). ``progress(epoch, mean_loss)`` after each epoch.
    ``class_weights``: (K,) weights of the classes in the loss (None: all 1)."""
    if not scenes:
        raise ParameterError("fit_context: no scenes to fit on")
    if epochs < 1 or hidden < 1 or batch_size < 1 or not lr > 0:
        raise ParameterError(f"fit_context: epochs, hidden and batch_size must be >= 1 and lr > 0, got "
                             f"{epochs}, {hidden}, {batch_size}, {lr}")
    feats = np.concatenate([np.asarray(f, np.float32) for f, _ in scenes])
    labels = np.concatenate([np.asarray(y).astype(np.int64).reshape(-1) for _, y in scenes])
    if feats.ndim != 2 or len(feats) != len(labels):
        raise ParameterError(f"fit_context: features must be (n, F) with labels (n,), got {feats.shape} and {labels.shape}")
    keep = labels != IGNORE
    if np.any((labels[keep] < 0) | (labels[keep] >= num_classes)):
        raise ParameterError(f"fit_context: labels must be class indices 0..{num_classes - 1} or {IGNORE}")
    weight = None
    if class_weights is not None:
        weight = torch.tensor(list(class_weights), dtype=torch.float32)
        if weight.shape != (num_classes,) or not bool(torch.all(weight > 0)):
            raise ParameterError(f"fit_context: class_weights must be {num_classes} numbers > 0, got {list(class_weights)}")
    x, y = torch.from_numpy(feats[keep]), torch.from_numpy(labels[keep])
    n = len(x)
    if n == 0:
        raise ParameterError("fit_context: the scenes hold no labelled points to fit on")
    if n < batch_size:
        batch_size = max(1, n)
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    net = ContextNet(x.shape[1], num_classes, hidden)
    steps = n // batch_size
    opt = torch.optim.Adam(net.parameters(), lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=epochs * steps)
    losses: list[float] = []
    t0 = time.perf_counter()
    net.train()
    for epoch in range(epochs):
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for i in range(steps):
            b = perm[i * batch_size:(i + 1) * batch_size]
            loss = torch.nn.functional.cross_entropy(net(x[b]), y[b], weight=weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach())
        losses.append(total / steps)
        if progress is not None:
            progress(epoch + 1, losses[-1])
    net.eval()
    return net, {"points": float(n), "seconds": time.perf_counter() - t0, "first_loss": losses[0],
                 "last_loss": losses[-1]}
