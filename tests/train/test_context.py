"""Fitting a context stage: the loss falls and the stage learns what its features say; bad input refused."""

from __future__ import annotations

import numpy as np
import pytest

from lidarinspect.core.errors import ParameterError
from lidarinspect.train.context import fit_context


def _scenes(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 6)).astype(np.float32)
    y = (x[:, 0] > 0).astype(np.int64) + 2 * (x[:, 3] > 0.5)  # 4 classes from two features
    y[:50] = 255  # ignored points do not count
    return [(x[: n // 2], y[: n // 2]), (x[n // 2:], y[n // 2:])]


def test_fit_lowers_the_loss_and_separates_the_classes():
    scenes = _scenes()
    net, info = fit_context(scenes, num_classes=4, hidden=32, epochs=10, batch_size=64, seed=1)
    assert info["points"] == 4000 - 50 and info["last_loss"] < 0.5 * info["first_loss"]
    x, y = _scenes(seed=7)[0]
    import torch

    with torch.no_grad():
        pred = net(torch.from_numpy(x)).argmax(1).numpy()
    keep = y != 255
    assert np.mean(pred[keep] == y[keep]) > 0.95


def test_fit_is_deterministic_for_a_seed():
    a, _ = fit_context(_scenes(n=600), 4, hidden=8, epochs=1, batch_size=64, seed=3)
    b, _ = fit_context(_scenes(n=600), 4, hidden=8, epochs=1, batch_size=64, seed=3)
    assert all(np.array_equal(p.detach(), q.detach()) for p, q in zip(a.parameters(), b.parameters(), strict=True))


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="no scenes"):
        fit_context([], 4)
    x, y = _scenes(n=100)[0]
    with pytest.raises(ParameterError, match="class indices"):
        fit_context([(x, np.full(len(x), 9))], 4)
    with pytest.raises(ParameterError, match="labels"):
        fit_context([(x, y[:10])], 4)
    with pytest.raises(ParameterError, match="epochs"):
        fit_context([(x, y)], 4, epochs=0)
    with pytest.raises(ParameterError, match="no labelled points"):
        fit_context([(x, np.full(len(x), 255))], 4)
    with pytest.raises(ParameterError, match="class_weights must be 4"):
        fit_context([(x, y)], 4, class_weights=[1.0, 2.0])
    with pytest.raises(ParameterError, match="class_weights"):
        fit_context([(x, y)], 4, class_weights=[1.0, 0.0, 1.0, 1.0])


def test_a_class_weight_raises_that_class_recall():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3000, 2)).astype(np.float32)
    y = (x[:, 0] + 0.8 * rng.normal(size=3000) > 0.6).astype(np.int64)  # overlapping classes, 1 the rarer

    def recall(weights):
        import torch

        net, _ = fit_context([(x, y)], 2, hidden=8, epochs=4, batch_size=64, seed=0, class_weights=weights)
        with torch.no_grad():
            pred = net(torch.from_numpy(x)).argmax(1).numpy()
        return np.mean(pred[y == 1] == 1)

    assert recall([1.0, 4.0]) > recall(None) + 0.1
