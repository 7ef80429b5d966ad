"""Statistics shared by the studies' reports."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats

#: Significance level of the stars.
ALPHA = 0.05


def ttest(a: Sequence[float], b: Sequence[float], equal_var: bool = True) -> tuple[float, float]:
    """
    Two-tailed two-sample t-test (``scipy.stats.ttest_ind``).

    :param a: one sample (MADDPG's seeds)
    :param b: the other (the best baseline's seeds)
    :param equal_var: Student's test (True, scipy's default) or Welch's
    :return: the t statistic and the p-value (nan with fewer than 2 values in a sample)
    """
    if len(a) < 2 or len(b) < 2:
        return math.nan, math.nan
    with warnings.catch_warnings():  # nearly identical samples (e.g. MSR 100% on every seed): scipy warns
        warnings.simplefilter("ignore", RuntimeWarning)
        res = stats.ttest_ind(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_var=equal_var)
    return float(res.statistic), float(res.pvalue)


def sample_std(values: Sequence[float]) -> float:
    """
    :param values: one value per seed
    :return: the sample standard deviation (``ddof=1``), nan with fewer than 2 values
    """
    return float(np.std(np.asarray(values, dtype=float), ddof=1)) if len(values) > 1 else math.nan


def share_below(values: Sequence[float], bound: float) -> float:
    """
    :param values: one value per seed
    :param bound: the value to beat (e.g. a paper's mean, lower is better)
    :return: the fraction of values strictly below ``bound``, nan without values
    """
    return float(np.mean(np.asarray(values, dtype=float) < bound)) if len(values) else math.nan
