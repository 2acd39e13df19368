"""The calibration benchmark's own arithmetic: the logistic fit and the expected calibration error."""

from __future__ import annotations

import numpy as np

from app.pipeline.shares import Shares
from app.pipeline.types import Valence
from benchmarks.accuracy import ece, share_error
from benchmarks.calibration import fit_logistic, logistic


def test_the_logistic_fit_recovers_a_known_map_and_calibrates_it() -> None:
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1, 4000)
    y = (rng.uniform(0, 1, 4000) < 1 / (1 + np.exp(-(6 * x - 3)))).astype(float)
    a, b = fit_logistic(x, y)
    assert abs(a - 6) < 0.6 and abs(b + 3) < 0.3
    raw = list(zip(x.tolist(), (y > 0).tolist(), strict=True))
    fitted = [(logistic(c, (a, b)), r) for c, r in raw]
    before, after = ece(raw), ece(fitted)
    assert before is not None and after is not None and after < 0.03 < before


def test_share_error_is_in_points_over_the_three_valences() -> None:
    shares = Shares(10, (6, 0, 4), (0,) * 7)  # 60 / 0 / 40 %
    truth = [Valence.POSITIVE] * 5 + [Valence.NEGATIVE] * 5 + [None] * 3  # 50 / 0 / 50 %, no-face frames left out
    assert share_error(shares, truth) == 20 / 3
    assert ece([]) is None
