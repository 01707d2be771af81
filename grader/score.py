"""Metrics and the grade mapping: pure functions on arrays (numpy, OpenCV, flip-evaluator).

Images are float32 RGB in [0, 1], shape (H, W, 3); masks are bool (H, W). Every metric is
evaluated only on the object's footprint, inside its bounding box.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

K1, K2 = 0.01, 0.03
_LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


def gaussian_kernel(sigma: float, truncate: float = 3.5) -> np.ndarray:
    """1-D normalised Gaussian taps, radius ``int(truncate * sigma + 0.5)`` as in scipy.ndimage."""
    radius = int(truncate * sigma + 0.5)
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
    x = np.ascontiguousarray(im1, dtype=np.float32)
    y = np.ascontiguousarray(im2, dtype=np.float32)
    k = gaussian_kernel(sigma)
    ux, uy = _blur(x, k), _blur(y, k)
    vx = _blur(x * x, k) - ux * ux
    vy = _blur(y * y, k) - uy * uy
    vxy = _blur(x * y, k) - ux * uy
    c1 = (K1 * data_range) ** 2
    c2 = (K2 * data_range) ** 2
    return ((2 * ux * uy + c1) * (2 * vxy + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2))


def ssim_rgb_map(im1: np.ndarray, im2: np.ndarray, *, sigma: float = 1.5) -> np.ndarray:
    """Mean over the RGB channels of :func:`ssim_map` (skimage's ``channel_axis`` convention)."""
    return np.mean([ssim_map(im1[..., c], im2[..., c], sigma=sigma) for c in range(im1.shape[-1])], axis=0)


def bbox(mask: np.ndarray, pad: int, shape: tuple[int, int]) -> tuple[slice, slice] | None:
    """Bounding box of ``mask`` grown by ``pad`` pixels and clipped to ``shape``; None if empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return None
    return (slice(max(rows[0] - pad, 0), min(rows[-1] + pad + 1, shape[0])),
            slice(max(cols[0] - pad, 0), min(cols[-1] + pad + 1, shape[1])))


def luminance(img: np.ndarray) -> np.ndarray:
    return img @ _LUMA


def _corr(a: np.ndarray, b: np.ndarray) -> float | None:
    a = a - a.mean()
    b = b - b.mean()
    den = float(np.sqrt((a * a).sum() * (b * b).sum()))
    if den < 1e-12:
        return None
    return float((a * b).sum() / den)


def relief_progress(student: np.ndarray, starter: np.ndarray, reference: np.ndarray, mask: np.ndarray,
                    *, sigma: float = 2.0) -> tuple[float | None, float | None]:
    """How far a render moved from the starter towards the reference, as two correlations.

    ``signed``: Pearson correlation of (student - starter) with (reference - starter), luminance.
    ``relief``: correlation of the magnitudes of the high-pass-filtered changes (change minus its
    Gaussian blur with ``sigma`` pixels): is the reference's relief pattern there at all, even
    lit wrongly? Both are None where the reference does not differ from the starter.
    """
    ds = luminance(student) - luminance(starter)
    dr = luminance(reference) - luminance(starter)
    k = gaussian_kernel(sigma)
    hs = np.abs(ds - _blur(ds, k))
    hr = np.abs(dr - _blur(dr, k))
    return _corr(ds[mask], dr[mask]), _corr(hs[mask], hr[mask])


def flip_map(reference: np.ndarray, test: np.ndarray) -> np.ndarray:
    """NVIDIA FLIP (Andersson et al., "FLIP: A Difference Evaluator for Alternating Images",
    HPG 2020) error map for LDR sRGB images in [0, 1], at the default 67 pixels per degree."""
    import flip_evaluator

    err, _, _ = flip_evaluator.evaluate(np.ascontiguousarray(reference, dtype=np.float32),
                                        np.ascontiguousarray(test, dtype=np.float32), "LDR",
                                        applyMagma=False, computeMeanError=False)
    return np.asarray(err, dtype=np.float32).reshape(reference.shape[:2])


@dataclass
class CaseMetrics:
    ssim: float  # mean SSIM over the footprint
    ssim_low: float  # low percentile of the SSIM map over the footprint
    relief: float | None
    progress: float | None
    flip: float | None
    identical: bool
    coverage: float  # share of the reference footprint the student covered
    footprint_px: int
    excluded_px: int  # footprint pixels left out because the reference is non-finite there


def case_metrics(student: np.ndarray, reference: np.ndarray, starter: np.ndarray,
                 student_cov: np.ndarray, reference_cov: np.ndarray, *, excluded: np.ndarray | None = None,
                 sigma: float = 1.5, percentile: float = 5.0, highpass_sigma: float = 2.0,
                 with_flip: bool = False) -> CaseMetrics:
    """All metrics of one case. Images are 8-bit-quantised renders converted to float [0, 1]."""
    footprint = student_cov | reference_cov
    if excluded is not None:
        excluded = excluded & footprint
        footprint = footprint & ~excluded
    n_ref = int(reference_cov.sum())
    coverage = float((student_cov & reference_cov).sum() / n_ref) if n_ref else 0.0
    pad = int(3.5 * max(sigma, highpass_sigma) + 0.5)
    box = bbox(footprint, pad, footprint.shape)
    n_excluded = int(excluded.sum()) if excluded is not None else 0
    if box is None:
        return CaseMetrics(0.0, 0.0, None, None, None, False, coverage, 0, n_excluded)
    s, r, st, m = student[box], reference[box], starter[box], footprint[box]
    identical = bool(np.array_equal(s, r))
    smap = ssim_rgb_map(s, r, sigma=sigma)[m]
    signed, relief = relief_progress(s, st, r, m, sigma=highpass_sigma)
    flip = float(flip_map(r, s)[m].mean()) if with_flip else None
    return CaseMetrics(float(smap.mean(dtype=np.float64)), float(np.percentile(smap, percentile)),
                       relief, signed, flip, identical, coverage, int(m.sum()), n_excluded)


def similarity(metrics: CaseMetrics, starter: CaseMetrics) -> float:
    """Similarity normalised so the starter scores 0 and the reference 1.

    The SSIM error (1 - SSIM) of the mean and of the low percentile are each divided by the
    starter's; the worse of the two counts, so a local error the mean hides still costs.
    """
    if metrics.identical:
        return 1.0
    def norm(v: float, v0: float) -> float:
        return (1.0 - v) / max(1.0 - v0, 1e-6)
    err = max(norm(metrics.ssim, starter.ssim), norm(metrics.ssim_low, starter.ssim_low))
    return float(np.clip(1.0 - err, 0.0, 1.0))


def case_score(metrics: CaseMetrics, starter: CaseMetrics, relief_credit: float, min_coverage: float = 0.5) -> float:
    """Score of one case in [0, 1]: similarity, or partial credit for visible relief progress."""
    if metrics.footprint_px == 0 or metrics.coverage < min_coverage:
        return 0.0
    partial = relief_credit * max(metrics.relief or 0.0, 0.0)
    return float(max(similarity(metrics, starter), partial))


def points(case_scores: list[float], *, zero_at: float, full_at: float, max_score: float) -> float:
    """Mean case score mapped linearly from [zero_at, full_at] to [0, max_score]."""
    if not case_scores:
        return 0.0
    raw = float(np.mean(case_scores))
    return float(np.clip((raw - zero_at) / (full_at - zero_at), 0.0, 1.0) * max_score)
