"""End-to-end grading through real worker processes and real EGL renders."""

import pytest

from grader.engine import assignment
from grader.engine.result import Status
from grader.instructor import calibrate
from grader.sandbox import PoolConfig, WorkerPool
from grader.sandbox.pool import cpu_seconds
from tests.conftest import ENDLESS, requires_course, shader, variant

pytestmark = pytest.mark.egl


def test_reference_scores_max_and_starter_at_most_5_percent(pool):
    ref = pool.grade(shader("reference.frag")).result
    assert ref.status == Status.graded and ref.score == ref.max_score
    assert all(c.identical for c in ref.cases)
    starter = pool.grade(shader("starter.frag")).result
    assert starter.status == Status.graded
    assert starter.score <= 0.05 * starter.max_score
    assert ref.assets == "builtin"
    assert len([c for c in ref.cases if not c.visible]) >= 2


def _check_calibration(p):
    report = calibrate.run(assignment.load("ggsample09"), p)
    outside = [(r.file, r.result.status.value, r.result.score, (r.low, r.high)) for r in report.rows if not r.inside]
    assert not outside, outside
    assert report.gap is not None and report.gap >= report.margin, report.gap
    # issue 17: the worst known-good and the best known-bad at least 11 points apart on both asset
    # sets (11.3 / 14.6 on llvmpipe; the calibration margin keeps a point for other renderers)
    assert report.gap >= 11.0, report.gap
    assert len([r for r in report.rows if r.good]) >= 12 and len([r for r in report.rows if not r.good]) >= 10


def test_calibration_bands_builtin(pool):
    _check_calibration(pool)


@requires_course
def test_calibration_bands_course(course_pool):
    _check_calibration(course_pool)
    assert course_pool.grade(shader("reference.frag")).result.assets == "course"


def test_nan_shader_is_flagged(pool):
    # sqrt of a negative number is NaN: the left half of the texture turns into NaN pixels
    r = pool.grade(variant("  fc = texture(color, tc)", "  fc = sqrt(tc.x - 0.5) * texture(color, tc)")).result
    assert r.status == Status.graded
    assert "nonfinite" in r.flags
    assert sum(c.nonfinite_pixels for c in r.cases) > 1000
    assert r.score < 50  # half the sphere is black where the course window shows NaN


def test_infinite_loop_times_out_and_pool_recovers(pool):
    # the loop's result feeds the output, so no compiler may remove it
    loop = ENDLESS
    r = pool.grade(loop).result
    assert r.status == Status.timeout
    # within the documented bound in wall seconds: at most two tries (one confirmation when the
    # machine was shared), each given up at the backstop; a CPU budget takes longer than its
    # seconds on a machine other tests share (make test runs two at once)
    assert r.elapsed_s < 2 * pool.config.timeout_s * pool.config.backstop_factor
    assert pool.grade(shader("reference.frag")).result.score == 100


MACRO_BOMB = ("#version 410 core\n" + "".join(f"#define A{i} A{i-1} A{i-1}\n" for i in range(1, 40)).replace("A0 A0", "x x")
              + "out vec4 fc;\nvoid main(){ float x = 1.0; fc = vec4(A39); }\n").encode()


def test_macro_bomb_is_rejected_before_the_driver(pool):
    r = pool.grade(MACRO_BOMB).result
    assert r.status == Status.rejected
    assert r.message == "macro 'A17' expands to 131,072 tokens; the grader accepts at most 100,000 tokens per macro"


def test_real_compiler_crash_gives_crashed_and_pool_recovers():
    """With the pre-check off, the macro bomb reaches Mesa's preprocessor and segfaults it."""
    with WorkerPool(PoolConfig(workers=1, precheck=False, timeout_s=30)) as p:
        r = p.grade(MACRO_BOMB).result
        assert r.status == Status.crashed, r.message
        assert "crashed" in r.message and "on 2 workers" in r.message  # retried once, crashed again
        after = p.grade(shader("reference.frag")).result
        assert after.status == Status.graded and after.score == 100


def test_a_worker_killed_from_outside_costs_no_verdict():
    """A worker that dies of something not the submission's doing (here SIGKILL, as the kernel's
    OOM killer sends) is replaced: killed mid-grading, the submission is graded again on another
    worker; killed while idle, the next submission goes to a fresh worker. Either way the student
    gets a grade."""
    import os
    import signal
    import threading
    import time

    slow = variant("  fc = texture(color, tc)", "  float x = tc.x;\n  for (int i = 0; i < 4000; ++i) x = fract(x * 1.0001 + 0.1);\n"
                   "  fc = (0.5 + 1e-6 * x) * texture(color, tc)")  # seconds of shading on llvmpipe
    with WorkerPool(PoolConfig(workers=1, timeout_s=60)) as p:
        expected = p.grade(slow).result
        assert expected.status == Status.graded, expected.message
        (worker,) = p._workers
        # How far a grading has got is read from the worker's own CPU time where the shader runs
        # on the CPU (llvmpipe), not from the wall clock: on a machine shared with other tests a
        # wall-clock half of one grading can be all of the next (CI: 5.7 s, then 2.4 s). The kill
        # comes once the worker has spent half the CPU seconds a warm grading of this shader costs
        # it, so it lands mid-grading however loaded the machine. On a GPU the shading is not the
        # worker's CPU time, and the machine is not the one the suite saturates: half the warm
        # grading's wall time there.
        clock = (lambda: cpu_seconds(worker.proc.pid) or 0.0) if worker.cpu_clock else time.perf_counter
        t0 = clock()
        assert p.grade(slow).result.score == expected.score
        half = (clock() - t0) / 2
        assert half > 0.2, half  # the shader keeps the worker busy long enough to be caught at it
        done, killed = threading.Event(), threading.Event()

        def kill_half_way() -> None:
            start = clock()
            while not done.is_set():
                if clock() - start >= half:
                    os.kill(worker.proc.pid, signal.SIGKILL)
                    killed.set()
                    return
                time.sleep(0.005)

        killer = threading.Thread(target=kill_half_way, daemon=True)  # never keeps pytest from exiting
        killer.start()
        try:
            r = p.grade(slow).result
        finally:
            done.set()
            killer.join(5)
        assert killed.is_set()  # it was still grading when the kill came
        assert r.status == Status.graded and r.score == expected.score, r.message
        assert "retried_after_crash" in r.flags
        assert not worker.proc.is_alive() and worker not in p._workers

        (worker,) = p._workers
        os.kill(worker.proc.pid, signal.SIGKILL)
        worker.proc.join(5)
        r = p.grade(shader("reference.frag")).result
        assert r.status == Status.graded and r.score == 100 and "retried_after_crash" not in r.flags, r.message
        assert worker not in p._workers and len(p._workers) == 1


@pytest.mark.alone  # it saturates the machine: no other test beside it
def test_hostile_neighbours_do_not_change_good_grades(pool):
    from grader.lab import samples

    a = assignment.load("ggsample09")
    good = samples.calibration_samples(a)[:8]
    solo = {s.name: pool.grade(s.data).result.score for s in good}
    hostile = [h for h in samples.hostile_samples(a) if h.name in ("endless-loop", "nan-factory", "binary-junk", "2MB-file")]
    items = [(("good", s.name), s.data) for s in good] + [(("bad", h.name), h.data) for h in hostile]
    items = items[::2] + items[1::2]
    results = {k: o.result for k, o in pool.grade_many(items)}
    assert len(results) == len(items)
    for (kind, name), r in results.items():
        if kind == "good":
            assert r.status == Status.graded and r.score == solo[name], name
        else:
            assert r.status == next(h.expect for h in hostile if h.name == name), (name, r.status)


def test_missing_semicolon_reports_the_students_line(pool):
    src = b"\n\n" + variant("vec3 nl = normalize(l);", "vec3 nl = normalize(l)")
    line = src.decode().split("\n").index("  vec3 nl = normalize(l)") + 1
    r = pool.grade(src).result
    assert r.status == Status.compile_error
    assert r.diagnostics[0].line == line
    assert r.score == 0


def test_undeclared_identifier_line_with_bom_and_crlf(pool):
    text = variant("vec3 nh = normalize(h);", "vec3 nh = normalize(nm);").decode()
    line = text.split("\n").index("  vec3 nh = normalize(nm);") + 1
    r = pool.grade(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode()).result
    assert r.status == Status.compile_error
    assert r.diagnostics[0].line == line and "'nm' undeclared" in r.diagnostics[0].message


def test_renamed_input_is_a_link_error(pool):
    r = pool.grade(variant("in vec3 l;", "in vec3 light;").replace(b"normalize(l)", b"normalize(light)")).result
    assert r.status == Status.link_error
    assert "'light'" in r.diagnostics[0].message and r.diagnostics[0].line is not None


def test_discard_everything_scores_zero(pool):
    r = pool.grade(variant("void main(void)\n{", "void main(void)\n{\n  discard;")).result
    assert r.status == Status.graded and r.score == 0 and "empty_render" in r.flags


def test_background_only_scores_zero(pool):
    r = pool.grade(variant("  fc = texture(color, tc) * (iamb + idiff) + step(texture(normal, tc).w, 0.0) * ispec;",
                           "  fc = vec4(1.0, 1.0, 1.0, 0.0);")).result
    assert r.status == Status.graded and r.score == 0


def test_shader_ignoring_inputs_still_renders(pool):
    """`l` and `h` unused: nv becomes inactive in the linked program; binding must skip it."""
    flat = b"#version 410 core\nin vec2 tc;\nuniform sampler2D color;\nout vec4 fc;\nvoid main(){ fc = texture(color, tc); }\n"
    r = pool.grade(flat).result
    assert r.status == Status.graded and r.cases and all(c.coverage > 0.99 for c in r.cases)
    const = b"#version 410 core\nout vec4 fc;\nvoid main(){ fc = vec4(0.5); }\n"
    assert pool.grade(const).result.status == Status.graded


@pytest.mark.parametrize("data,why", [(bytes(range(256)) * 8, "binary"), (b"", "empty"), (b"// x\n" * 20000, "limit")])
def test_bad_files_are_rejected(pool, data, why):
    r = pool.grade(data).result
    assert r.status == Status.rejected and why in r.message


def test_hidden_cases_are_reduced_for_students(pool):
    r = pool.grade(shader("calibration/bad/b03_no_spec_gating.frag")).result.for_student()
    hidden = [c for c in r.cases if not c.visible]
    assert hidden and all(c.ssim is None and c.relief is None for c in hidden)
    assert all(c.ssim is not None for c in r.cases if c.visible)


def test_images_for_visible_cases_only(pool):
    out = pool.grade(shader("calibration/bad/b05_flipped_y.frag"), images=True, flip=True)
    visible = {c.name for c in out.result.cases if c.visible}
    assert set(out.images) == visible
    for pngs in out.images.values():
        assert set(pngs) == {"student", "reference", "diff"}
        assert all(p.startswith(b"\x89PNG") for p in pngs.values())
    assert all(c.flip is not None and c.flip > 0 for c in out.result.cases if c.visible)


def test_flip_picture_is_flips_own_magma_picture(pool):
    """The FLIP difference picture reuses the metric's error map; it must be the very picture
    flip_evaluator draws itself (applyMagma), pixel for pixel."""
    import io

    import flip_evaluator
    import numpy as np
    from PIL import Image

    def rgb(png):
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    out = pool.grade(shader("calibration/bad/b05_flipped_y.frag"), images=True, flip=True)
    for case, pngs in out.images.items():
        student, reference = rgb(pngs["student"]), rgb(pngs["reference"])
        assert not np.array_equal(student, reference)
        heat, _, _ = flip_evaluator.evaluate(reference.astype(np.float32) / 255, student.astype(np.float32) / 255,
                                             "LDR", applyMagma=True, computeMeanError=False)
        own = np.rint(np.clip(np.asarray(heat), 0, 1) * 255).astype(np.uint8).reshape(student.shape)
        assert np.array_equal(rgb(pngs["diff"]), own), case


def test_closing_a_busy_pool_abandons_its_task_and_starts_no_worker():
    """close() kills a busy worker; its submission is abandoned ("shut down"), not graded again
    on a freshly started worker."""
    import multiprocessing
    import threading
    import time

    loop = ENDLESS
    before = set(multiprocessing.active_children())  # other tests' pools
    p = WorkerPool(PoolConfig(workers=1, timeout_s=60))
    box = {}
    t = threading.Thread(target=lambda: box.update(outcome=p.grade(loop)))
    t.start()
    time.sleep(1.0)
    p.close()
    t.join(30)
    assert not t.is_alive()
    r = box["outcome"].result
    assert r.status == Status.crashed and "shut down" in r.message, r.message
    assert box["outcome"].abandoned  # the service leaves such a submission queued, not failed
    time.sleep(0.5)
    assert not [c for c in set(multiprocessing.active_children()) - before if c.is_alive()]


def test_a_closed_pool_answers_at_once():
    p = WorkerPool(PoolConfig(workers=1))
    p.close()
    out = p.grade(shader("reference.frag"))
    assert out.result.status == Status.crashed and "shut down" in out.result.message and out.abandoned


def _line_of(src: bytes, needle: str) -> int:
    return next(k for k, text in enumerate(src.decode().split("\n"), 1) if needle in text)


def test_student_mistakes_are_never_crashed(pool):
    """Each of these once came back ``crashed`` ("internal grader error", or two dead workers):
    an ``#include`` (moderngl raised KeyError), a ``#line`` that moved the driver's line past
    the end of the file (IndexError), a preprocessor error and an ``#error`` after leading blank
    lines (no line at all), a function-like macro bomb and an absurd array (segfaults)."""
    include = variant("void main(void)", '#extension GL_ARB_shading_language_include : require\n#include "x"\nvoid main(void)')
    r = pool.grade(include).result
    assert r.status == Status.compile_error and r.diagnostics[0].line == _line_of(include, "#include")
    assert r.diagnostics[0].message == 'cannot include "x": the grader compiles your one file, so #include is not available'

    shifted = variant("vec3 nl = normalize(l);", "#line 1000\nvec3 nl = normalize(l)")
    r = pool.grade(shifted).result
    assert r.status == Status.compile_error and r.diagnostics[0].line == _line_of(shifted, "vec3 nl = normalize(l)")
    assert "missing ';'" in r.diagnostics[0].message

    pre = b"\n\n\n" + variant("void main(void)", "#error students wrote this\nvoid main(void)")
    r = pool.grade(pre).result
    assert r.status == Status.compile_error
    assert [(d.line, d.message) for d in r.diagnostics] == [(_line_of(pre, "#error"), "#error students wrote this")]
    bad_if = variant("void main(void)", "#if 1 +\n#endif\nvoid main(void)")
    r = pool.grade(bad_if).result
    assert r.status == Status.compile_error and r.diagnostics[0].line == _line_of(bad_if, "#if 1 +")

    bomb = variant("void main(void)", "#define D1(x) x x\n" + "".join(f"#define D{k}(x) D{k-1}(D{k-1}(x))\n" for k in range(2, 7))
                   + "float f(float x) { return D6(D6(x)); }\nvoid main(void)")
    array = variant("  fc = texture(color, tc)", "  float big[100000000];\n  big[int(tc.x)] = 1.0;\n  fc = big[0] * texture(color, tc)")
    for data in (bomb, array):
        r = pool.grade(data).result
        assert r.status == Status.rejected and "retried_after_crash" not in r.flags, r.message


def test_commented_out_code_does_not_refuse_a_correct_shader(pool):
    old = "  // float old = 1.0 + 2.0 + 3.0; commented out code, kept for later\n" * 350
    data = variant("void main(void)", "/*\n" + old + "*/\nvoid main(void)")
    assert len(data) > 18_000
    r = pool.grade(data).result
    assert r.status == Status.graded and r.score == 100, r.message


def test_flag_wording_is_one_table():
    """The result message, the feedback line and the page say what each flag means from one
    table (grader.engine.result.FLAGS), in the words they always used."""
    from grader.engine.result import FLAG_TEXT, FLAGS, Result, summary_text
    from grader.instructor.feedback import feedback
    from grader.instructor.run import Entry

    flags = {"empty_render", "nonfinite", "missing_object"}
    assert summary_text(41.04, 100, flags) == ("41.04 / 100; some pixels are NaN or infinite (check normalize() of zero "
                                               "vectors and divisions); nothing was drawn")
    assert summary_text(100, 100, set()) == "100 / 100"
    assert summary_text(88.6666, 100, set()) == "88.67 / 100"  # the grade's own precision: its cases' points add up to it
    r = Result(assignment="ggsample09", status=Status.graded, score=41, flags=sorted(flags))
    assert feedback(r, Entry("s1", "S", "file")) == "41/100; some pixels are NaN/Inf; nothing was drawn"
    assert set(FLAG_TEXT) == set(FLAGS) >= {"nonfinite", "empty_render", "missing_object", "reference_nonfinite",
                                            "retried_after_crash"}
    assert FLAG_TEXT["missing_object"] == "Less than half of the object was drawn."


def test_an_atlas_case_shades_every_texel_and_the_reference_scores_100_against_itself(pool):
    """A texture-space case (``kind = "atlas"``, docs/TRADEOFF.md) added through overrides: the
    sphere drawn at its texture coordinates covers the whole atlas (the mesh's texture-space
    footprint is [0, 1]^2), at the texture's resolution, front and back hemispheres alike; the
    reference scores 100 against itself, a mistake still loses points there, and the default
    case set is untouched."""
    import json

    from grader.lab import tradeoff

    a = assignment.load("ggsample09")
    assert tradeoff.atlas_vertex(a) == "ggsample09_atlas.vert"
    cases = [c.model_dump(exclude_defaults=True) for c in a.spec.cases] + tradeoff.atlas_cases(a, 2)
    loaded = assignment.load("ggsample09", {"cases": cases})
    atlas = [c for c in loaded.spec.cases if c.is_atlas]
    assert len(atlas) == 2 and atlas[1].uniforms and not any(c.is_atlas for c in a.spec.cases)
    over = json.dumps({"cases": cases})
    ref = pool.grade(shader("reference.frag"), overrides=over, timeout_s=10.0).result
    bad = pool.grade(shader("calibration/bad/b10_fixed_light.frag"), overrides=over, timeout_s=10.0).result
    assert ref.status == Status.graded and ref.score == 100 and not ref.flags
    by_name = {c.name: c for c in ref.cases}
    for case in atlas:
        r = by_name[case.name]
        assert r.identical and r.coverage == 1.0
        assert r.footprint_px == 1024 * 512  # one fragment per texel of the built-in 1024x512 textures
    assert by_name["atlas-2"].score == 1.0
    assert {c.name: c.score for c in bad.cases}["atlas-2"] < 0.9
    with pytest.raises(ValueError, match="needs vertex"):
        assignment.load("ggsample09", {"cases": [{"name": "x", "t": 0.0, "kind": "atlas"}]})
