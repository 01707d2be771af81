"""Metrics: the fast SSIM equals scikit-image's; edge cases stay finite."""

import numpy as np
import pytest
from skimage.metrics import structural_similarity

from grader.engine import metrics as score


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_ssim_equals_skimage(seed):
    rng = np.random.RandomState(seed)
    a = rng.random_sample((97, 131)).astype(np.float32)
    b = np.clip(a + rng.normal(0, 0.1, a.shape), 0, 1).astype(np.float32)
    ref_mean, ref_map = structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
                                              use_sample_covariance=False, data_range=1.0, full=True)
    ours = score.ssim_map(a, b, sigma=1.5)
    # the mean SSIM (what structural_similarity returns) agrees to 1e-6; single pixels of this
    # pure-noise input differ by float32 rounding of the variances (a few 1e-6)
    assert abs(float(ours[5:-5, 5:-5].mean(dtype=np.float64)) - ref_mean) < 1e-6
    assert np.abs(ours - ref_map).max() < 1e-5


def test_prepared_ssim_equals_skimage_on_a_render_crop():
    """The grading path (reference statistics reused) gives skimage's map on the same crop."""
    rng = np.random.RandomState(7)
    ref8 = (rng.random_sample((60, 80, 3)) * 255).astype(np.uint8)
    stu8 = np.clip(ref8.astype(int) + rng.randint(-20, 21, ref8.shape), 0, 255).astype(np.uint8)
    cov = np.ones((60, 80), bool)
    prep = score.prepare(ref8, ref8, cov, cov)
    s = score.luminance(stu8.astype(np.float32) / 255)
    r = score.luminance(ref8.astype(np.float32) / 255)
    _, ref_map = structural_similarity(r, s, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
                                       data_range=1.0, full=True)
    ours = prep.moments.ssim_map(s)
    assert abs(float(ours[5:-5, 5:-5].mean(dtype=np.float64)) - float(ref_map[5:-5, 5:-5].mean(dtype=np.float64))) < 1e-6
    assert np.abs(ours - ref_map).max() < 1e-5


def test_identical_images_score_one():
    a = np.random.RandomState(3).random_sample((40, 40, 3)).astype(np.float32)
    m = score.ssim_map(a[..., 0], a[..., 0])
    assert np.allclose(m, 1.0, atol=1e-6)


def _metrics(student, ref, starter, s_cov, r_cov):
    return score.case_metrics(student, ref, starter, s_cov, r_cov)


def test_empty_footprint_scores_zero_and_finite():
    z = np.zeros((32, 32, 3), np.float32)
    none = np.zeros((32, 32), bool)
    m = _metrics(z, z, z, none, none)
    assert m.footprint_px == 0 and m.ssim == 0.0
    starter = m
    assert score.case_score(m, starter, 0.6) == 0.0


def test_constant_images_are_finite():
    one = np.ones((32, 32, 3), np.float32)
    half = one * 0.5
    cov = np.ones((32, 32), bool)
    m = _metrics(half, one, one, cov, cov)
    assert np.isfinite(m.ssim) and np.isfinite(m.ssim_low)
    assert m.relief is None  # the reference does not differ from the starter: no progress measure
    assert 0.0 <= score.case_score(m, m, 0.6) <= 1.0


def test_points_mapping():
    assert score.points([1.0, 1.0], zero_at=0.05, full_at=0.97, max_score=100) == 100
    assert score.points([0.0], zero_at=0.05, full_at=0.97, max_score=100) == 0
    assert 40 < score.points([0.5], zero_at=0.05, full_at=0.97, max_score=100) < 60


@pytest.mark.parametrize("n,q", [(1, 5.0), (2, 5.0), (1000, 5.0), (12345, 1.0), (7, 50.0)])
def test_low_percentile_equals_numpy(n, q):
    v = np.random.RandomState(n).random_sample(n).astype(np.float32)
    assert score.low_percentile(v, q) == pytest.approx(float(np.percentile(v, q)), abs=1e-7)


def _cm(ssim: float, ssim_low: float, flip: float | None = None) -> score.CaseMetrics:
    return score.CaseMetrics(ssim, ssim_low, None, None, flip, False, 1.0, 100, 0)


def test_similarity_metrics_are_a_registry_the_spec_validates_against():
    from pydantic import ValidationError

    from grader.engine import similarity
    from grader.engine.assignment import Scoring

    assert {"ssim+low", "ssim", "flip"} <= set(similarity.METRICS)
    for m in similarity.METRICS.values():
        assert "20" in m.doc and ("Wang" in m.doc or "Andersson" in m.doc), m.name  # the paper in the docstring
    assert [n for n, m in similarity.METRICS.items() if m.needs_flip] == ["flip"]
    student, starter = _cm(0.9, 0.6, 0.2), _cm(0.5, 0.2, 0.4)
    # the formulas of the if/elif the registry replaced, bit for bit
    assert score.similarity(student, starter) == float(np.clip(1.0 - max((1.0 - 0.9) / max(1.0 - 0.5, 1e-6),
                                                                           (1.0 - 0.6) / max(1.0 - 0.2, 1e-6)), 0.0, 1.0))
    assert score.similarity(student, starter, "ssim") == float(np.clip(1.0 - (1.0 - 0.9) / max(1.0 - 0.5, 1e-6), 0.0, 1.0))
    assert score.similarity(student, starter, "flip") == float(np.clip(1.0 - 0.2 / max(0.4, 1e-6), 0.0, 1.0))
    with pytest.raises(ValueError, match="needs FLIP values"):
        score.similarity(_cm(0.9, 0.6), starter, "flip")
    with pytest.raises(ValidationError, match=r"unknown metric 'nope'; known: ssim\+low, ssim, flip"):
        Scoring(metric="nope")
    with pytest.raises(ValueError, match="unknown metric"):
        score.similarity(student, starter, "nope")


def test_a_new_metric_is_one_registration():
    from grader.engine import similarity
    from grader.engine.assignment import Scoring

    @similarity.register("ssim-low-only")
    def ssim_low_only(metrics, starter):
        """The low percentile of the SSIM map alone (Wang et al., IEEE TIP 13(4), 2004)."""
        return similarity.relative(1.0 - metrics.ssim_low, 1.0 - starter.ssim_low)

    try:
        assert Scoring(metric="ssim-low-only").metric == "ssim-low-only"
        assert score.similarity(_cm(0.9, 0.6), _cm(0.5, 0.2), "ssim-low-only") == pytest.approx(0.5)
        with pytest.raises(ValueError, match="registered already"):
            similarity.register("ssim-low-only")(ssim_low_only)
    finally:
        del similarity.METRICS["ssim-low-only"]


def test_ssim_constants_are_wangs():
    c1, c2 = score.ssim_constants(1.0)
    assert (c1, c2) == (np.float32(0.01 ** 2), np.float32(0.03 ** 2))
    assert score.kernel_radius(1.5) == 5 and score.gaussian_kernel(1.5).size == 11


def test_flip_sees_a_half_size_case_at_half_the_pixels_per_degree():
    """FLIP's filters are sized in degrees of visual angle. The grader's default is FLIP's own
    (67.02 pixels per degree, passed as no parameter at all, so full-size cases score as they
    always did); a case drawn at ``scale`` 0.5 and shown as large is prepared at half of it, and
    an edge a pixel wide then spans twice the visual angle, so it costs more."""
    rng = np.random.RandomState(3)
    ref = rng.randint(0, 256, (48, 48, 3)).astype(np.uint8)
    test = ref.copy()
    test[:, 24:] = np.clip(test[:, 24:].astype(int) + 40, 0, 255).astype(np.uint8)
    default = score.flip_map(ref, test)
    assert score.FLIP_PPD == pytest.approx(67.0206, abs=1e-4)
    import flip_evaluator  # FLIP told the same ppd explicitly gives the same map: the default is FLIP's own

    told, _, used = flip_evaluator.evaluate(ref.astype(np.float32) / 255, test.astype(np.float32) / 255, "LDR", applyMagma=False,
                                            computeMeanError=False, parameters={"ppd": score.FLIP_PPD})
    assert used["ppd"] == pytest.approx(score.FLIP_PPD) and np.allclose(told.reshape(default.shape), default, atol=1e-6)
    half = score.flip_map(ref, test, score.FLIP_PPD * 0.5)
    assert not np.array_equal(half, default)
    cov = np.ones((48, 48), bool)
    prep = score.prepare(ref, ref, cov, cov, flip_ppd=score.FLIP_PPD * 0.5, with_flip=True)
    m = score.measure(test, cov, prep, with_flip=True)
    assert prep.flip_ppd == score.FLIP_PPD * 0.5 and m.flip == pytest.approx(float(half.mean()), rel=1e-6)


def test_case_points_add_up_to_the_grade():
    """Each case ramped on its own (0.05 -> 0, 0.95 -> full), weighted 3 : 1 : 1, out of 100: the
    parts are 100 * 3/5 * 0.9444.. = 56.67, 100 * 1/5 * 0.2778.. = 5.56 and 14.44, which add up to
    the grade, 76.67; three equal cases out of 10 split the rounding step instead of losing it."""
    grade, parts = score.case_points([0.9, 0.3, 0.7], zero_at=0.05, full_at=0.95, max_score=100, weights=[3, 1, 1])
    assert (grade, parts) == (76.67, [56.67, 5.56, 14.44]) and round(sum(parts), 2) == grade
    assert grade == round(score.points([0.9, 0.3, 0.7], zero_at=0.05, full_at=0.95, max_score=100, weights=[3, 1, 1]), 2)
    assert score.case_points([1.0] * 3, zero_at=0.05, full_at=0.95, max_score=10) == (10.0, [3.34, 3.33, 3.33])
    assert score.case_points([0.0, 0.01], zero_at=0.05, full_at=0.95, max_score=100) == (0.0, [0.0, 0.0])
    assert score.shares([0.6] * 5 + [0.5] * 4, 100) == [12.0] * 5 + [10.0] * 4
    assert score.shares([1, 1, 1], 1.0) == [0.34, 0.33, 0.33]


def test_the_tradeoff_plot_stacks_labels_of_points_that_coincide(tmp_path):
    """Configurations of nearly equal time and error (the MSAA rows) are named one above the
    other, not printed on top of each other; a point with room keeps the plain offset, and one
    at the right edge is named on its left, inside the axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from grader.lab import tradeoff

    rows = [dict(config="gold", median_ms=900.0, mean_err=0.0, pareto=False),
            dict(config="1x 2xMSAA", median_ms=140.0, mean_err=0.38, pareto=False),
            dict(config="1x 4xMSAA", median_ms=128.0, mean_err=0.38, pareto=False),
            dict(config="1x default + 6 poses", median_ms=110.0, mean_err=0.38, pareto=False),
            dict(config="0.25x", median_ms=14.0, mean_err=1.7, pareto=True),
            dict(config="2x, 4x MSAA, default + 6 poses", median_ms=2000.0, mean_err=0.3, pareto=False)]
    fig, ax = plt.subplots(figsize=(8, 5), dpi=120)
    for r in rows[1:]:
        ax.scatter(r["median_ms"], r["mean_err"])
    ax.set_xscale("log")
    ax.autoscale_view()
    tradeoff._labels(ax, rows[1:], fig.dpi)
    offsets = {t.get_text(): t.xyann[1] for t in ax.texts}
    sides = {t.get_text(): t.get_ha() for t in ax.texts}
    plt.close(fig)
    assert offsets["0.25x"] == 4.0 and sides["0.25x"] == "left"
    assert sides["2x, 4x MSAA, default + 6 poses"] == "right"  # at the right edge: named on its left
    stacked = sorted(offsets[n] for n in ("1x 2xMSAA", "1x 4xMSAA", "1x default + 6 poses"))
    assert stacked == pytest.approx([4.0, 4.0 + 9.6, 4.0 + 2 * 9.6])  # one line (1.2 em of 8 pt) apart
    tradeoff.plot(rows, tmp_path / "t.png")
    assert (tmp_path / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_an_assignment_whose_points_cannot_be_shown_to_the_hundredth_is_refused():
    """Grades and case points are shown to 0.01 and add up there: a max_score of 0.005, an
    infinite weight or a NaN one would break the sum (or the arithmetic), and the spec says so."""

    from grader.engine import assignment

    with pytest.raises(assignment.SpecError, match="not a whole number of hundredths"):
        assignment.load("ggsample09", {"assignment": {"max_score": 0.005}})
    with pytest.raises(assignment.SpecError, match="greater than 0"):
        assignment.load("ggsample09", {"assignment": {"max_score": 0}})
    spec = assignment.load("ggsample09").spec
    cases = [c.model_dump(exclude_defaults=True) for c in spec.cases]
    cases[0]["weight"] = float("inf")
    with pytest.raises(assignment.SpecError, match="finite"):
        assignment.load("ggsample09", {"cases": cases})
    assert assignment.load("ggsample09", {"assignment": {"max_score": 7.5}}).spec.assignment.max_score == 7.5
