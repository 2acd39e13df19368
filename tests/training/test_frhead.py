"""The facerec head's fit (benchmarks/frhead.py): standardisation folded into the saved layer, and the
views a photo is seen as."""

from __future__ import annotations

import numpy as np
import torch

from benchmarks.frhead import bare_box, fit_head, views


def _blobs(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Seven well-separated classes on features of very different scales and offsets (as pooled
    activations are), so a fit that forgot to fold its standardisation back would misread them."""
    y = np.arange(n) % 7
    centres, scale, offset = rng.normal(0, 3, (7, 12)), rng.uniform(0.01, 50, 12), rng.uniform(-100, 100, 12)
    x = (centres[y] + rng.normal(0, 0.5, (n, 12))) * scale + offset
    return x.astype(np.float32), y


def test_the_fitted_layer_reads_raw_features_as_the_standardised_fit_does() -> None:
    rng = np.random.default_rng(3)
    x, y = _blobs(700, rng)
    layer = fit_head(x, y, l2=1e-3)
    with torch.no_grad():
        pred = layer(torch.from_numpy(x)).argmax(1).numpy()
    assert (pred == y).mean() > 0.95
    test_x, test_y = _blobs(350, np.random.default_rng(3))  # the same centres and scales, new noise
    with torch.no_grad():
        assert (layer(torch.from_numpy(test_x)).argmax(1).numpy() == test_y).mean() > 0.9


def test_sample_weights_move_the_boundary_towards_the_lighter_class() -> None:
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.normal(-1, 1, (400, 1)), rng.normal(1, 1, (400, 1))]).astype(np.float32)
    y = np.array([0] * 400 + [1] * 400)
    even = fit_head(x, y, l2=1e-4)
    heavy = fit_head(x, y, l2=1e-4, sample_weight=np.where(y == 0, 3.0, 1.0))
    grid = torch.linspace(-3, 3, 601)[:, None]
    with torch.no_grad():
        # where class 0 stops winning: further right when its samples count more
        edge_even = grid[(even(grid).argmax(1) == 0)].max().item()
        edge_heavy = grid[(heavy(grid).argmax(1) == 0)].max().item()
    assert abs(edge_even) < 0.3
    assert edge_heavy > edge_even + 0.2


def test_a_photo_is_seen_as_its_bare_box_then_its_augmented_views() -> None:
    crop = np.random.default_rng(0).integers(0, 255, (140, 112, 3), dtype=np.uint8)
    box = bare_box(crop)
    assert box.shape[:2] == (100, 80)  # 140 / 1.4, 112 / 1.4: the box inside a 0.2 margin
    assert np.array_equal(box, crop[20:120, 16:96])
    seen = views(crop, 3, np.random.default_rng(1))
    assert len(seen) == 4 and np.array_equal(seen[0], box)
    assert all(v.ndim == 3 and v.shape[2] == 3 and v.size for v in seen)
