"""The similarity metrics a case's score can be based on (``[scoring] metric`` in the spec).

A registry, name -> :class:`Metric`. Each metric is a function of a submission's
:class:`CaseMetrics` and the starter's that returns a normalised error,
0 for the reference and 1 for the starter; :func:`grader.engine.metrics.similarity` turns it into
a similarity in [0, 1]. The spec accepts exactly the registered names, so a new metric built from
the measurements :func:`~grader.engine.metrics.measure` takes (``ssim``, ``ssim_low``, ``flip``,
``relief``, ``progress``, ``correlation``) is one registration::

    @register("ssim-low")
    def ssim_low(metrics, starter):
        \"\"\"The low percentile of the SSIM map alone (Wang et al. 2004, ...).\"\"\"
        return relative(1.0 - metrics.ssim_low, 1.0 - starter.ssim_low)

As with scikit-image's metrics, every parameter is explicit and the docstring names the paper.
A metric that needs a measurement ``CaseMetrics`` does not hold yet needs it added to
``measure`` too. Pure Python (no numpy), so validating a spec stays cheap.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass

MIN_STARTER_ERROR = 1e-6  # a starter error below this (the starter nearly is the reference) divides by this instead


@dataclass
class CaseMetrics:
    """What :func:`~grader.engine.metrics.measure` found for one case, the input of every metric.
    Defined here beside the registry (and re-exported by :mod:`~grader.engine.metrics`) so the
    registry stays pure Python and needs nothing from the numpy side."""

    ssim: float  # mean SSIM over the footprint
    ssim_low: float  # low percentile of the SSIM map over the footprint
    relief: float | None
    progress: float | None
    flip: float | None
    identical: bool
    coverage: float  # share of the reference footprint the student covered
    footprint_px: int
    excluded_px: int  # footprint pixels left out because the reference is non-finite there
    correlation: float | None = None  # Pearson correlation of student and reference luma


ErrorFn = Callable[[CaseMetrics, CaseMetrics], float]


@dataclass(frozen=True)
class Metric:
    name: str
    error: ErrorFn  # (submission's metrics, starter's metrics) -> normalised error, reference 0, starter 1
    needs_flip: bool  # FLIP must be computed for the submission and the starter
    doc: str


METRICS: dict[str, Metric] = {}


def register(name: str, *, needs_flip: bool = False) -> Callable[[ErrorFn], ErrorFn]:
    """Register ``fn(metrics, starter) -> error`` under ``name`` (the spec's ``[scoring] metric``)."""
    def add(fn: ErrorFn) -> ErrorFn:
        if name in METRICS:
            raise ValueError(f"metric {name!r} is registered already")
        METRICS[name] = Metric(name, fn, needs_flip, inspect.getdoc(fn) or "")
        return fn
    return add


def names() -> list[str]:
    return list(METRICS)


def lookup(name: str) -> Metric:
    try:
        return METRICS[name]
    except KeyError:
        raise ValueError(f"unknown metric {name!r} (known: {', '.join(METRICS)})") from None


def relative(error: float, starter_error: float, floor: float = MIN_STARTER_ERROR) -> float:
    """``error`` as a share of the starter's error (at least ``floor``)."""
    return error / max(starter_error, floor)


@register("ssim+low")
def ssim_and_low(metrics: CaseMetrics, starter: CaseMetrics) -> float:
    """The worse of two SSIM errors (1 - SSIM), each relative to the starter's: of the mean over
    the footprint and of the low percentile of the SSIM map, so a local error the mean hides still
    costs. SSIM after Wang, Bovik, Sheikh & Simoncelli, "Image quality assessment: from error
    visibility to structural similarity", IEEE TIP 13(4), 2004. The default (docs/TRADEOFF.md)."""
    return max(relative(1.0 - metrics.ssim, 1.0 - starter.ssim),
               relative(1.0 - metrics.ssim_low, 1.0 - starter.ssim_low))


@register("ssim")
def ssim_mean(metrics: CaseMetrics, starter: CaseMetrics) -> float:
    """The mean SSIM error (1 - SSIM) over the footprint, relative to the starter's (Wang et al.,
    IEEE TIP 13(4), 2004)."""
    return relative(1.0 - metrics.ssim, 1.0 - starter.ssim)


@register("flip", needs_flip=True)
def flip_mean(metrics: CaseMetrics, starter: CaseMetrics) -> float:
    """The mean NVIDIA FLIP error over the footprint, relative to the starter's. Andersson,
    Nilsson, Akenine-Möller, Oskarsson, Åström & Fairchild, "FLIP: A Difference Evaluator for
    Alternating Images", Proc. ACM Comput. Graph. Interact. Tech. 3(2) (HPG 2020)."""
    if metrics.flip is None or starter.flip is None:
        raise ValueError("the flip metric needs FLIP values")
    return relative(metrics.flip, starter.flip)
