"""Metrics and the grade mapping: pure functions on arrays (numpy, OpenCV, flip-evaluator).

Images are float32 RGB in [0, 1], shape (H, W, 3); masks are bool (H, W). Every metric is
evaluated only on the object's footprint, inside its bounding box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from grader.engine import similarity as _similarity
from grader.engine.rounding import shares  # noqa: F401 - shares is part of this module's API
from grader.engine.rounding import steps as _steps
from grader.engine.similarity import CaseMetrics  # defined beside the metric registry; part of this module's API

K1, K2 = 0.01, 0.03  # Wang et al.'s stabilising constants: C1 = (K1 * L)^2, C2 = (K2 * L)^2
TRUNCATE = 3.5  # Gaussian windows reach this many sigmas (11 taps at sigma 1.5)
MIN_COVERAGE = 0.5  # a render covering less of the reference's footprint scores 0 (flag missing_object)
_LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


def kernel_radius(sigma: float, truncate: float = TRUNCATE) -> int:
    """Taps either side of the centre of :func:`gaussian_kernel`: ``int(truncate * sigma + 0.5)``."""
    return int(truncate * sigma + 0.5)


def ssim_constants(data_range: float) -> tuple[np.float32, np.float32]:
    """SSIM's C1 and C2 for images spanning ``data_range``."""
    return np.float32((K1 * data_range) ** 2), np.float32((K2 * data_range) ** 2)


def gaussian_kernel(sigma: float, truncate: float = TRUNCATE) -> np.ndarray:
    """1-D normalised Gaussian taps, radius ``int(truncate * sigma + 0.5)`` as in scipy.ndimage."""
    radius = kernel_radius(sigma, truncate)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return (k / k.sum()).astype(np.float32)


def _blur(img: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    # BORDER_REFLECT is scipy.ndimage's mode="reflect" (d c b a | a b c d).
    return cv2.sepFilter2D(img, cv2.CV_32F, kernel, kernel, borderType=cv2.BORDER_REFLECT)


def ssim_map(im1: np.ndarray, im2: np.ndarray, *, sigma: float = 1.5, data_range: float = 1.0) -> np.ndarray:
    """Per-pixel SSIM of two single-channel float images.

    Follows Wang, Bovik, Sheikh & Simoncelli, "Image quality assessment: from error visibility to
    structural similarity", IEEE TIP 13(4), 2004: Gaussian window with ``sigma`` pixels (11 taps
    for 1.5), population covariance, K1 = 0.01, K2 = 0.03, constants from ``data_range``.
    Numerically the map of ``skimage.metrics.structural_similarity(..., gaussian_weights=True,
    use_sample_covariance=False, full=True)``, computed with OpenCV separable filters in float32.
    """
    return Moments.of(im2, gaussian_kernel(sigma), data_range).ssim_map(np.ascontiguousarray(im1, dtype=np.float32))


@dataclass
class Moments:
    """The side of :func:`ssim_map` that one image fixes: its values centred on the middle of
    the range (variances do not change, and float32 loses far less to cancellation in
    E[x^2] - E[x]^2), their Gaussian mean, and the terms of Wang's formula that do not depend on
    the other image. Computed once per reference, reused for every submission."""

    centred: np.ndarray
    mean: np.ndarray  # Gaussian mean of ``centred``
    two_mean: np.ndarray  # 2 * mean of the image itself
    mean2_c1: np.ndarray  # mean^2 + C1
    var_c2: np.ndarray  # variance + C2
    kernel: np.ndarray
    data_range: float

    @classmethod
    def of(cls, img: np.ndarray, kernel: np.ndarray, data_range: float) -> Moments:
        mid = np.float32(data_range / 2)
        centred = np.ascontiguousarray(img, dtype=np.float32) - mid
        mean = _blur(centred, kernel)
        var = _blur(centred * centred, kernel) - mean * mean
        uy = mean + mid
        c1, c2 = ssim_constants(data_range)
        return cls(centred, mean, 2 * uy, uy * uy + c1, var + c2, kernel, data_range)

    def ssim_map(self, s: np.ndarray) -> np.ndarray:
        """SSIM map of ``s`` against this image, in place where it can be (the hot path)."""
        k = self.kernel
        mid = np.float32(self.data_range / 2)
        c1, c2 = ssim_constants(self.data_range)
        s0 = s - mid
        mu = _blur(s0, k)
        mu2 = mu * mu
        var = _blur(s0 * s0, k)
        var -= mu2
        var += self.var_c2  # denominator's second factor: var_s + var_r + C2
        cov = _blur(s0 * self.centred, k)
        mu_r_mu = mu * self.mean
        cov -= mu_r_mu
        cov *= 2
        cov += c2  # numerator's second factor: 2 cov + C2
        mu += mid  # mu is now the student's mean
        num = mu * self.two_mean
        num += c1
        num *= cov
        mu *= mu
        mu += self.mean2_c1
        mu *= var
        num /= mu
        return num


def bbox(mask: np.ndarray, pad: int, shape: tuple[int, int]) -> tuple[slice, slice] | None:
    """Bounding box of ``mask`` grown by ``pad`` pixels and clipped to ``shape``; None if empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return None
    return (slice(max(rows[0] - pad, 0), min(rows[-1] + pad + 1, shape[0])),
            slice(max(cols[0] - pad, 0), min(cols[-1] + pad + 1, shape[1])))


def luminance(img: np.ndarray) -> np.ndarray:
    """Rec. 709 luma of (gamma-encoded) RGB, float32."""
    return img[..., 0] * _LUMA[0] + img[..., 1] * _LUMA[1] + img[..., 2] * _LUMA[2]


FLIP_PPD = 3840 * math.pi / 180  # FLIP's default viewing (67.02): a 0.7 m wide 3840-pixel monitor seen from 0.7 m


def case_flip_ppd(case, frame_ratio: float = 1.0) -> float:
    """FLIP's pixels per degree for an assignment ``case`` (its ``kind`` and ``scale``): FLIP's
    default for a full-size case, in proportion for a smaller picture of the same view seen as
    large (a half-size case, or ``frame_ratio``: the renderer's width over the spec's, as the
    sweeps use). An atlas case is no view and keeps its own size whatever the renderer's."""
    if case.kind == "atlas":
        return FLIP_PPD
    return FLIP_PPD * case.scale * frame_ratio


def flip_map(reference: np.ndarray, test: np.ndarray, ppd: float = FLIP_PPD) -> np.ndarray:
    """NVIDIA FLIP (Andersson et al., "FLIP: A Difference Evaluator for Alternating Images",
    HPG 2020) error map, in [0, 1] per pixel, for LDR sRGB images: float in [0, 1] or 8-bit
    (read as value / 255), at ``ppd`` pixels per degree of visual angle (FLIP's filters are sized
    in degrees: a case drawn at half size and seen as large as a full one has half the pixels per
    degree). Identical images give zeros without running FLIP, the costliest of the metrics."""
    reference, test = (im.astype(np.float32) / np.float32(255.0) if im.dtype == np.uint8 else im
                       for im in (reference, test))
    if np.array_equal(reference, test):
        return np.zeros(reference.shape[:2], np.float32)
    import flip_evaluator

    err, _, _ = flip_evaluator.evaluate(np.ascontiguousarray(reference, dtype=np.float32),
                                        np.ascontiguousarray(test, dtype=np.float32), "LDR",
                                        applyMagma=False, computeMeanError=False,
                                        parameters={} if ppd == FLIP_PPD else {"ppd": float(ppd)})
    return np.asarray(err, dtype=np.float32).reshape(reference.shape[:2])


@dataclass
class _Side:
    """The reference side of the correlations on one footprint: values centred, sum of squares."""

    centred: np.ndarray
    sumsq: float

    @classmethod
    def of(cls, values: np.ndarray) -> _Side:
        if values.size == 0:
            return cls(values, 0.0)
        c = values - np.float32(values.mean(dtype=np.float64))
        return cls(c, float(np.dot(c, c)))

    def corr(self, values: np.ndarray) -> float | None:
        """Pearson correlation of ``values`` (same pixels) with this side; None if either is flat."""
        c = values - np.float32(values.mean(dtype=np.float64))
        den = float(np.sqrt(float(np.dot(c, c)) * self.sumsq))
        if den < 1e-12:
            return None
        return float(np.dot(c, self.centred)) / den


@dataclass
class Prepared:
    """Reference-side statistics of one case, computed once per worker and reused for every
    submission: crops, the reference's SSIM moments, the reference's relief change, and the
    reference side of every correlation on the reference's own footprint (the footprint of
    nearly every submission that draws the object where the reference does)."""

    reference: np.ndarray  # (h, w, 3) float32 crop, 8-bit quantised values (for FLIP)
    reference8: np.ndarray  # (h, w, 3) uint8 crop, for the exact-match short cut
    moments: Moments  # of the reference's luma
    reference_cov: np.ndarray  # (h, w) bool
    excluded: np.ndarray  # (h, w) bool: reference non-finite
    starter_lum: np.ndarray
    relief_r: np.ndarray  # |high-pass(luminance(reference - starter))|
    signed_r: np.ndarray  # luminance(reference - starter)
    hp_kernel: np.ndarray
    percentile: float
    flip_ppd: float = FLIP_PPD  # pixels per degree FLIP assumes for this case (scaled with a half-size case)
    starter_metrics: CaseMetrics | None = None
    # the footprint of a student whose coverage equals the reference's, and the sides on it
    own_idx: np.ndarray | None = None  # flat indices of reference_cov & ~excluded
    sides: dict[str, _Side] | None = None
    n_reference: int = 0  # pixels the reference covers, excluded ones included

    def __post_init__(self):
        self.own_idx = np.flatnonzero(self.reference_cov & ~self.excluded)
        self.sides = self._sides(self.own_idx)
        self.n_reference = int(np.count_nonzero(self.reference_cov))

    @property
    def reference_lum(self) -> np.ndarray:
        """The reference's luma minus data_range / 2."""
        return self.moments.centred

    @property
    def data_range(self) -> float:
        return self.moments.data_range

    def _sides(self, idx: np.ndarray) -> dict[str, _Side]:
        return {"relief": _Side.of(np.take(self.relief_r, idx)), "signed": _Side.of(np.take(self.signed_r, idx)),
                "lum": _Side.of(np.take(self.reference_lum, idx))}


def luma8(rgb8: np.ndarray) -> np.ndarray:
    """Rec. 709 luma in [0, 1] of an 8-bit RGB image, float32 (:func:`luminance` of ``rgb8 / 255``)."""
    return cv2.transform(rgb8.astype(np.float32), _LUMA8)


_LUMA8 = (_LUMA / np.float32(255.0)).reshape(1, 3).astype(np.float32)


def prepare(reference8: np.ndarray, starter8: np.ndarray, reference_cov: np.ndarray, starter_cov: np.ndarray,
            excluded: np.ndarray | None = None, *, sigma: float = 1.5, percentile: float = 5.0,
            highpass_sigma: float = 2.0, data_range: float = 1.0, with_flip: bool = False,
            flip_ppd: float = FLIP_PPD) -> Prepared:
    """Precompute the reference side of :func:`measure` for one case (crops already taken)."""
    ref = reference8.astype(np.float32) / np.float32(255.0)
    hk = gaussian_kernel(highpass_sigma)
    ref_lum = luma8(reference8)
    st_lum = luma8(starter8)
    dr = ref_lum - st_lum
    prep = Prepared(ref, np.ascontiguousarray(reference8), Moments.of(ref_lum, gaussian_kernel(sigma), data_range),
                    reference_cov, excluded if excluded is not None else np.zeros_like(reference_cov),
                    st_lum, np.abs(dr - _blur(dr, hk)), dr, hk, percentile, flip_ppd)
    prep.starter_metrics = measure(starter8, starter_cov, prep, with_flip=with_flip)
    return prep


def measure(student8: np.ndarray, student_cov: np.ndarray, prep: Prepared, *, with_flip: bool = False,
            flip_error: np.ndarray | None = None) -> CaseMetrics:
    """All metrics of one case for an 8-bit student crop aligned with the prepared reference.

    SSIM (mean and low percentile of the map, on Rec. 709 luma as Wang et al. grade grey-level
    images) is taken over the footprint, the union
    of both coverages less pixels where the reference is non-finite. Two progress measures say
    how far the render moved from the starter towards the reference: ``progress`` is the Pearson
    correlation of the luminance changes (student - starter vs reference - starter); ``relief``
    correlates the magnitudes of their high-pass parts (change minus its Gaussian blur), which
    asks whether the reference's relief pattern is there at all, even when it is lit wrongly.
    Both are None where the reference does not differ from the starter. With ``with_flip`` the
    mean FLIP error over the footprint too, from ``flip_error`` (:func:`flip_map` of this crop)
    where the caller has it already.
    """
    n_ref = prep.n_reference
    if np.array_equal(student_cov, prep.reference_cov):  # the usual case: the reference's own footprint
        assert prep.own_idx is not None and prep.sides is not None  # set in __post_init__
        idx, sides = prep.own_idx, prep.sides
        n_excluded = n_ref - idx.size
        coverage = 1.0 if n_ref else 0.0
    else:
        footprint = (student_cov | prep.reference_cov) & ~prep.excluded
        idx = np.flatnonzero(footprint)
        sides = None
        n_excluded = int(np.count_nonzero(prep.excluded & (student_cov | prep.reference_cov)))
        coverage = float(np.count_nonzero(student_cov & prep.reference_cov) / n_ref) if n_ref else 0.0
    n = int(idx.size)
    if n == 0:
        return CaseMetrics(0.0, 0.0, None, None, None, False, coverage, 0, n_excluded)
    if sides is not None and np.array_equal(student8, prep.reference8):
        return CaseMetrics(1.0, 1.0, 1.0, 1.0, 0.0 if with_flip else None, True, coverage, n, n_excluded, 1.0)
    if sides is None:
        sides = prep._sides(idx)
    s_lum = luma8(student8)
    smap = np.take(prep.moments.ssim_map(s_lum), idx)  # np.take: a flat gather, faster than [idx]
    ds = s_lum - prep.starter_lum
    hs = np.abs(ds - _blur(ds, prep.hp_kernel))
    relief = sides["relief"].corr(np.take(hs, idx))
    signed = sides["signed"].corr(np.take(ds, idx))
    correlation = sides["lum"].corr(np.take(s_lum, idx))
    flip = None
    if with_flip:
        if flip_error is None:
            flip_error = flip_map(prep.reference, student8, prep.flip_ppd)
        flip = float(np.take(flip_error, idx).mean())
    return CaseMetrics(float(smap.mean(dtype=np.float64)), low_percentile(smap, prep.percentile),
                       relief, signed, flip, False, coverage, n, n_excluded, correlation)


def low_percentile(values: np.ndarray, q: float) -> float:
    """``np.percentile(values, q)`` (linear interpolation) with one partial sort: the value at
    the lower rank, then the smallest value above it."""
    pos = (values.size - 1) * q / 100.0
    lo = int(np.floor(pos))
    part = np.partition(values, lo)
    hi = part[lo + 1:].min() if lo + 1 < values.size else part[lo]
    return float(part[lo] + (hi - part[lo]) * (pos - lo))


def case_metrics(student: np.ndarray, reference: np.ndarray, starter: np.ndarray,
                 student_cov: np.ndarray, reference_cov: np.ndarray, *, excluded: np.ndarray | None = None,
                 sigma: float = 1.5, percentile: float = 5.0, highpass_sigma: float = 2.0,
                 with_flip: bool = False) -> CaseMetrics:
    """One-shot metrics on float [0, 1] images (prepares the reference, then :func:`measure`)."""
    def q(img):
        return np.rint(np.clip(img, 0, 1) * 255).astype(np.uint8)
    prep = prepare(q(reference), q(starter), reference_cov, reference_cov, excluded, sigma=sigma,
                   percentile=percentile, highpass_sigma=highpass_sigma)
    return measure(q(student), student_cov, prep, with_flip=with_flip)


def similarity(metrics: CaseMetrics, starter: CaseMetrics, metric: str = "ssim+low") -> float:
    """Similarity normalised so the starter scores 0 and the reference 1: one minus the error of
    the registered ``metric`` (:mod:`grader.engine.similarity`: ``"ssim+low"``, the default,
    ``"ssim"``, ``"flip"``), clipped to [0, 1]. An identical render scores 1.
    """
    if metrics.identical:
        return 1.0
    err = _similarity.lookup(metric).error(metrics, starter)
    return float(np.clip(1.0 - err, 0.0, 1.0))


MIN_CORRELATION = 0.3  # relief credit needs a render that still looks like the object


def case_score(metrics: CaseMetrics, starter: CaseMetrics, relief_credit: float, min_coverage: float = MIN_COVERAGE,
               metric: str = "ssim+low", relief_allowed: bool = True) -> float:
    """Score of one case in [0, 1]: similarity, or partial credit for visible relief progress.

    Relief credit is only given to a render whose luma still correlates with the reference's
    (at least ``MIN_CORRELATION``): a black, NaN or constant frame also "changes" the relief
    pattern, by deleting it. ``relief_allowed=False`` withholds it: the grader does so for an
    unlit render (one that does not change when only the light moves, docs/FEEDBACK.md), whose
    "relief" is a texture's own pattern, not shading.
    """
    if metrics.footprint_px == 0 or metrics.coverage < min_coverage:
        return 0.0
    looks_like_it = relief_allowed and metrics.correlation is not None and metrics.correlation >= MIN_CORRELATION
    partial = relief_credit * max(metrics.relief or 0.0, 0.0) if looks_like_it else 0.0
    return float(max(similarity(metrics, starter, metric), partial))


def ramp(score: float | list[float] | np.ndarray, *, zero_at: float, full_at: float) -> np.ndarray:
    """A score in [0, 1] mapped linearly from [zero_at, full_at] to [0, 1], clipped."""
    return np.clip((np.asarray(score, dtype=np.float64) - zero_at) / (full_at - zero_at), 0.0, 1.0)


def case_points(case_scores: list[float], *, zero_at: float, full_at: float, max_score: float,
                weights: list[float] | None = None) -> tuple[float, list[float]]:
    """The grade under the per-case rule and each case's part of it, to 0.01: case i earns
    ``ramp(score_i) * weight_i / sum(weights) * max_score``, the grade is their sum.

    What a student reads must check out on a calculator, so the parts are rounded together,
    within each case's worth (``shares(weights, max_score)``, the "of Y points" every surface
    shows): a case at full marks shows exactly its worth, a case that earned nothing 0, and any
    other case less than its worth (so "full marks for this case" is ``points == max_points``);
    the parts add up to the grade, which is the exact sum rounded. Where no rounding can do all
    of that (the full cases' worths alone a hundredth off the rounded sum, and no other case to
    give or take it: two of three equal cases perfect at worths 33.33, the third 0, the exact sum
    66.67), the grade is the sum of the parts (66.66), a hundredth from the exact sum; the
    shipped assignments' worths are whole hundredths of equal weights, where this never happens.
    A NaN score (never produced by the grader, whose case scores are clipped) counts as 0."""
    w = np.ones(len(case_scores)) if weights is None else np.asarray(weights, dtype=np.float64)
    if not len(case_scores):
        return 0.0, []
    r = np.nan_to_num(ramp(case_scores, zero_at=zero_at, full_at=full_at), nan=0.0)
    exact = r * w / w.sum() * max_score * 100  # in hundredths
    worth = np.round(np.asarray(shares(list(w), max_score)) * 100)
    full, partial = r >= 1.0, (r > 0.0) & (r < 1.0)
    below = np.where(partial, np.maximum(worth - 1, 0), 0)  # a partial case stays below its worth
    parts = _steps(np.where(partial, exact, 0.0), int(round(round(float(exact.sum())) - worth[full].sum())), cap=below)
    if parts is None:  # nothing can absorb the full cases' rounding: each part on its own, the grade their sum
        parts = np.clip(np.round(np.where(partial, exact, 0.0)), 0, below)
    parts = np.where(full, worth, parts)
    return round(float(parts.sum()) / 100, 2), [round(float(v) / 100, 2) for v in parts]


def points(case_scores: list[float], *, zero_at: float, full_at: float, max_score: float,
           weights: list[float] | None = None, per_case: bool = True) -> float:
    """The grade: each case's score ramped from [zero_at, full_at] to [0, 1], then the cases'
    mean (weighted by their ``weights``, default equal) times ``max_score``.

    Ramping each case before the mean (``per_case``, the default) gives every case its own share of
    the points: a case can earn at most its share, so a case scored above ``full_at`` does not
    buy back a defect another case shows. With ``per_case=False`` the mean is taken first and
    ramped once, so near-perfect cases hide part of another case's defect: a shader whose one
    mistake shows in one condition out of five (ggsample09's ``b04_diffuse_only_bump``) kept 3.5
    of the points it lost there (docs/TRADEOFF.md, "One case, one share").
    """
    if not case_scores:
        return 0.0
    if per_case:
        return float(np.average(ramp(case_scores, zero_at=zero_at, full_at=full_at), weights=weights) * max_score)
    raw = float(np.average(case_scores, weights=weights))
    return float(ramp(raw, zero_at=zero_at, full_at=full_at) * max_score)
