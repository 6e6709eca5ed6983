"""Ensemble statistics: the macro-properties of N packings as one mean with its standard error.

A calibration with ``calibration.replicates: N`` runs every evaluation's tests on the same N
packings (common random numbers: a change of a micro-property is compared on the same
specimens). Each macro-property of the evaluation is the ensemble mean over the packings,
``m = (1/N) sum x_k``, with the standard error of the mean ``SE = s / sqrt(N)`` (``s`` the sample
standard deviation, ``N - 1`` degrees of freedom; unknown, None, for N = 1). The strength ratio
is the ratio of the means, ``sigma_c / |sigma_t|`` of the mean values (as Table 4 shows it), and
its standard error is the delta-method one: the SE of the mean of
``z_k = r (c_k / c - t_k / t)``, which keeps the covariance of the two strengths of a packing.

:func:`verification_statistics` summarises the held-out packings of the verification: mean,
sample standard deviation, count and error against the target of every property, each over the
packings whose test succeeded.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Ensemble", "ensemble", "verification_statistics"]

_RATIO = ("ratio", "sigma_c", "sigma_t")  # the derived property and its two strengths


@dataclass(frozen=True)
class Ensemble:
    """Macro-properties of N packings.

    ``macro``: the means (and the ratio of the mean strengths) of the properties every packing
    has; ``standard_errors``: the standard error of each mean (None when N = 1); ``values``:
    every packing's value of every property, in seed order (None where a packing's test gave
    none).
    """

    macro: dict[str, float]
    standard_errors: dict[str, float | None]
    values: dict[str, list[float | None]]


def _mean(xs: Sequence[float]) -> float:
    return math.fsum(xs) / len(xs)


def _sd(xs: Sequence[float]) -> float | None:
    """Sample standard deviation (N - 1 degrees of freedom); None for fewer than two values."""
    if len(xs) < 2:
        return None
    m = _mean(xs)
    return math.sqrt(math.fsum((x - m) ** 2 for x in xs) / (len(xs) - 1))


def _se(xs: Sequence[float]) -> float | None:
    sd = _sd(xs)
    return None if sd is None else sd / math.sqrt(len(xs))


def ensemble(per_packing: Sequence[Mapping[str, float]]) -> Ensemble:
    """The ensemble of the packings' macro-properties (one mapping per packing, seed order).

    A property is averaged when every packing has it (a failed test's properties are missing),
    in the order of the first packing; ``ratio`` is added when both strengths are there and the
    mean ``sigma_t`` is positive. With one packing the mean is its value, bit for bit.
    """
    keys: list[str] = []
    for p in per_packing:
        keys += [k for k in p if k != "ratio" and k not in keys]
    values: dict[str, list[float | None]] = {
        k: [float(p[k]) if k in p else None for p in per_packing] for k in keys
    }
    full = {k: [x for x in v if x is not None] for k, v in values.items()}
    full = {k: v for k, v in full.items() if v and len(v) == len(per_packing)}
    macro = {k: _mean(v) for k, v in full.items()}
    ses = {k: _se(v) for k, v in full.items()}
    if "sigma_c" in values and "sigma_t" in values:
        values["ratio"] = [
            c / t if c is not None and t is not None and t > 0 else None
            for c, t in zip(values["sigma_c"], values["sigma_t"], strict=True)
        ]
    if "sigma_c" in macro and "sigma_t" in macro and macro["sigma_t"] > 0:
        c, t = macro["sigma_c"], macro["sigma_t"]
        r = c / t
        macro["ratio"] = r
        ses["ratio"] = _se(
            [r * (ck / c - tk / t) for ck, tk in zip(full["sigma_c"], full["sigma_t"], strict=True)]
        )
    return Ensemble(macro, ses, values)


def verification_statistics(
    values: Mapping[str, Sequence[float | None]],
    targets: Mapping[str, float],
    keys: Sequence[str],
) -> dict[str, dict[str, Any]]:
    """Mean, sd, n and error of each property in ``keys`` over the held-out packings.

    Parameters
    ----------
    values
        Every packing's value of each property (None where its test failed).
    targets
        The effective targets.
    keys
        The properties to summarise (those with a target).

    Returns
    -------
    dict
        ``{property: {"mean", "sd", "n", "error"}}``: ``sd`` is the sample standard deviation
        (None for n < 2), ``error`` is ``mean / target - 1``; a property no packing measured has
        ``n`` 0 and the others None. The ratio is the ratio of the mean strengths over the
        packings that measured both, its ``sd`` that of the packings' ratios.
    """
    out: dict[str, dict[str, Any]] = {}
    for key in keys:
        if key == "ratio":
            pairs = [
                (c, t)
                for c, t in zip(values.get("sigma_c", ()), values.get("sigma_t", ()), strict=False)
                if c is not None and t is not None and t > 0
            ]
            n = len(pairs)
            mean = _mean([c for c, _ in pairs]) / _mean([t for _, t in pairs]) if n else None
            sd = _sd([c / t for c, t in pairs])
        else:
            xs = [float(x) for x in values.get(key, ()) if x is not None]
            n = len(xs)
            mean = _mean(xs) if n else None
            sd = _sd(xs)
        error = mean / targets[key] - 1.0 if mean is not None else None
        out[key] = {"mean": mean, "sd": sd, "n": n, "error": error}
    return out
