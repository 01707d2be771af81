"""One submission through render and score, with a warm renderer and cached references.

Runs inside a worker process (it drives :mod:`grader.engine.render`); the parent process only
sees :class:`~grader.engine.result.Result` objects and picture bytes. The pictures are encoded
by :mod:`grader.engine.pictures`, the findings drawn by :mod:`grader.engine.finder`.
"""

from __future__ import annotations

import hashlib
import io
import time
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import moderngl
import numpy as np

from grader.engine import assets as assets_mod
from grader.engine import explain, findings, intake, measure, pictures, scene, similarity
from grader.engine import metrics as score
from grader.engine.assignment import Assignment, Case
from grader.engine.config import cache_dir
from grader.engine.finder import Finder
from grader.engine.render import BuildError, Frame, Renderer
from grader.engine.result import CaseResult, Diagnostic, Result, Status, summary_text
from grader.fileio import atomic_write, one_at_a_time
from grader.i18n import N_, Text
from grader.version import __version__

# the engine's files whose code shapes the cached reference arrays: a change to one renders them afresh
_ENGINE_FILES = ("render.py", "scene.py", "assets.py", "grading.py", "findings.py", "finder.py", "measure.py")
_COVER_ALL = "#version 410 core\nout vec4 {out};\nvoid main() {{ {out} = vec4(1.0); }}\n"  # {out}: the fragment output


@dataclass
class Options:
    """Per-submission choices that do not change the grade."""

    images: bool = False  # pictures (student, reference, difference) of visible cases
    image_format: str = "png"  # "png" (lossless) or "jpeg" (q92 4:4:4, cheaper to encode: the service's previews)
    thumbnail: int = 0  # >0: a JPEG of the first visible case, this many pixels wide (bulk reports)
    range_check: bool = False  # count finite values outside [0, 1] (stress runs)
    flip: bool = False  # FLIP mean for visible cases (costly on a CPU: off unless asked for)
    measure: bool = True  # measured findings below full marks (docs/FEEDBACK.md); off only to time their cost


@dataclass
class Reference:
    """One case's reference side: where the object can be, and the prepared statistics."""

    case: Case
    region: tuple[slice, slice]  # the geometry's bounding box plus the filter margin
    prepared: score.Prepared
    geometry: np.ndarray  # (h, w) bool: every pixel the geometry covers inside the region
    reference_pictures: dict[str, bytes] = field(default_factory=dict)  # format -> bytes, encoded once


@dataclass
class Graded:
    result: Result
    images: dict[str, dict[str, bytes]] = field(default_factory=dict)
    png: bytes | None = None




class Grader:
    """Warm grading state for one assignment, asset set and render configuration."""

    def __init__(self, assignment: Assignment, asset_set: assets_mod.AssetSet, *,
                 size: tuple[int, int] | None = None, samples: int = 0, use_cache: bool = True, ctx=None):
        self.assignment = assignment
        self.spec = assignment.spec
        self.asset_set = asset_set
        self.renderer = Renderer(assignment, asset_set, size=size, samples=samples, ctx=ctx)
        self.vertex = {c.name: assignment.vertex_source(c) for c in self.spec.cases}
        self.stages = explain.Stages.of(assignment.vertex_source(), self.spec)  # names a student may paste
        self.finder = Finder(assignment, self.renderer, self.vertex)
        self.references = self._references(use_cache)
        self.textures = assets_mod.texture_set(asset_set, assignment)  # what every result records

    @property
    def timings(self) -> dict[str, float]:
        """Seconds the last grade spent on findings, by part (:attr:`Finder.timings`)."""
        return self.finder.timings

    # --- references ----------------------------------------------------------------------------

    def cache_key(self) -> str:
        digest = hashlib.sha256()
        for part in (self.assignment.fingerprint(), self.spec.model_dump_json(),
                     assets_mod.fingerprint(self.asset_set, self.assignment),
                     self.renderer.renderer_string, repr(self.renderer.size), repr(self.renderer.samples)):
            digest.update(part.encode())
        here = Path(__file__).parent
        for name in _ENGINE_FILES:
            digest.update((here / name).read_bytes())
        return digest.hexdigest()[:32]

    def _flip_ppd(self, case) -> float:
        """FLIP's pixels per degree for ``case`` on this renderer (``metrics.case_flip_ppd``)."""
        return score.case_flip_ppd(case, self.renderer.size[0] / self.spec.render.size[0])

    def _reference_arrays(self, use_cache: bool) -> dict[str, np.ndarray]:
        """The references' renders and the findings' extras, from the cache when it has them.

        Rendering them is the costliest thing a worker does before its first submission, and a
        pool starts its workers at once: with the cache, the first worker to need a key renders
        it while the others wait on the key's lock and then read what it wrote (a pool of three
        renders once, not three times). The arrays are a fact of the cache key's inputs, so which
        worker rendered them changes nothing."""
        path = cache_dir() / f"{self.assignment.name}-{self.cache_key()}.npz"
        self.references_source = "rendered"  # or "cache": where this grader's references came from
        if not use_cache:
            return self._rendered()
        arrays = self._cached(path)
        if arrays:
            self.references_source = "cache"
            return arrays
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError:
            pass  # a cache that cannot be made: render, and the write below says nothing
        with one_at_a_time(path.with_name(path.name + ".lock")):
            arrays = self._cached(path)  # rendered by another worker while this one waited
            if arrays:
                self.references_source = "cache"
            else:
                arrays = self._rendered()
                buf = io.BytesIO()
                np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # numpy's stub takes allow_pickle from **kwds
                try:
                    atomic_write(path, buf.getvalue())
                except OSError:
                    pass  # a full or read-only cache: the next worker renders again
        return arrays

    @staticmethod
    def _cached(path: Path) -> dict[str, np.ndarray]:
        """The arrays a cache file holds, or none (no file, or one a crash left unreadable)."""
        if not path.is_file():
            return {}
        try:
            with np.load(path) as data:
                return {k: data[k] for k in data.files}
        except (OSError, ValueError):
            return {}

    def _rendered(self) -> dict[str, np.ndarray]:
        arrays = self._render_references()
        arrays.update(self.finder.render_extras(arrays, self._region))
        return arrays

    def _references(self, use_cache: bool) -> list[Reference]:
        arrays = self._reference_arrays(use_cache)
        sc = self.spec.scoring
        refs, watched = [], []
        for case in self.spec.cases:
            a = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith(case.name + "/")}
            region = self._region(a["geometry"], case.scale)
            prep = score.prepare(a["ref/rgb"][region], a["starter/rgb"][region], a["ref/cov"][region],
                                 a["starter/cov"][region], a["ref/nonfinite"][region] & a["ref/cov"][region],
                                 sigma=sc.ssim_sigma * case.scale, percentile=sc.ssim_percentile,
                                 highpass_sigma=sc.highpass_sigma * case.scale,
                                 with_flip=similarity.lookup(sc.metric).needs_flip, flip_ppd=self._flip_ppd(case))
            refs.append(Reference(case, region, prep, np.ascontiguousarray(a["geometry"][region])))
            watched.append((case, region, a))
        self.finder.watch(watched)
        self.finder.watch_measure(arrays)
        return refs

    def _region(self, geometry: np.ndarray, scale: float = 1.0) -> tuple[slice, slice]:
        """The geometry's bounding box plus the widest filter's reach (filters scale with a pose's ``scale``)."""
        sc = self.spec.scoring
        pad = score.kernel_radius(max(sc.ssim_sigma, sc.highpass_sigma) * scale) + 1
        shape = geometry.shape
        return score.bbox(geometry, pad, shape) or (slice(0, shape[0]), slice(0, shape[1]))

    def _render_references(self) -> dict[str, np.ndarray]:
        arrays = {}
        for case in self.spec.cases:
            # Every fragment a student can write lies inside the geometry the vertex shader
            # rasterises; a fragment shader that writes everything marks it.
            cover_all = _COVER_ALL.format(out=self.spec.render.fragment_output)
            arrays[f"{case.name}/geometry"] = self.render_source(cover_all, case).coverage
            for role, frag in (("ref", self.spec.shaders.reference), ("starter", self.spec.shaders.starter)):
                frame = self.render_source(self.assignment.read(frag), case)
                arrays[f"{case.name}/{role}/rgb"] = frame.to_8bit()
                arrays[f"{case.name}/{role}/cov"] = frame.coverage
                arrays[f"{case.name}/{role}/nonfinite"] = frame.nonfinite
        return arrays

    def render_source(self, fragment: str, case: Case, jitter_rad: float = 0.0) -> Frame:
        """Render trusted source (references, instructors' ``grader render``)."""
        with self.renderer.program(fragment, self.assignment.vertex_source(case)) as program:
            return self.renderer.draw(program, case, jitter_rad)

    # --- grading -----------------------------------------------------------------------------

    def _begin(self, src: intake.Source, sha256: str):
        start = time.perf_counter()
        base = dict(assignment=self.assignment.name, max_score=self.spec.assignment.max_score,
                    assets=self.asset_set.kind, textures=self.textures, grader_version=__version__,
                    renderer=self.renderer.renderer_string,
                    source_sha256=sha256, notes=list(src.notes))

        def finish(**kw) -> Graded:
            return Graded(Result(**base, **kw, elapsed_s=round(time.perf_counter() - start, 4)))
        return finish

    def _build(self, stack: ExitStack, src: intake.Source, vertex_sources, finish):
        """Programs keyed by vertex source, each released when ``stack`` closes, or a finished
        :class:`Graded` with the interface's or the driver's errors."""
        problems = intake.check_interface(src, self.assignment.vertex_source())
        if problems:
            return None, finish(status=Status.link_error, diagnostics=[_diag(p) for p in problems],
                                message=Text(N_("%(problem)s (this links on some drivers but not on NVIDIA or AMD)"),
                                             {"problem": problems[0].as_text()}))
        try:
            return {vs: stack.enter_context(self.renderer.program(src.compile_text, vs))
                    for vs in dict.fromkeys(vertex_sources)}, None
        except BuildError as err:  # the programs built before it are released with the stack
            student_stage = err.stage in (None, "fragment")
            diags = intake.parse_log(err.log, src.line_offset if student_stage else 0,
                                     src.text if student_stage else None, self.stages)
            status = Status.link_error if err.kind == "link" else Status.compile_error
            return None, finish(status=status, diagnostics=[_diag(d) for d in diags],
                                message=diags[0].as_text() if diags else Text(N_("the shader did not build")))

    def grade(self, src: intake.Source, options: Options | None = None, sha256: str = "") -> Graded:
        """Build, render every case and score one submission."""
        finish = self._begin(src, sha256)
        self.finder.timings = dict.fromkeys(self.finder.timings, 0.0)
        with ExitStack() as stack:
            programs, failed = self._build(stack, src, self.vertex.values(), finish)
            if failed:
                return failed
            # Without self-occlusion and without a way to drop fragments, coverage is the geometry's
            # and the draws skip the depth buffer.
            known_coverage = scene.occlusion_free(self.spec) and not src.may_drop_fragments
            graded = self._score(programs, options or Options(), finish, known_coverage)
            r = graded.result
            # graded as Mesa sees it, and told what a strict core profile (macOS) would refuse
            r.findings += findings.core_profile_findings(src.text, self.spec.render.fragment_output)
            # what the linked program declares (always) and reads (below full marks)
            program = programs[self.assignment.vertex_source()]
            r.findings += self.finder.program_findings(src, program, below_full=r.score < r.max_score)
            if r.score < r.max_score and (options or Options()).measure:  # what the program computes (docs/FEEDBACK.md)
                measured = self.finder.measured(program, depth=not known_coverage)
                r.findings = measure.merge(r.findings, measured, self.finder.mistake_tags)
            return graded

    def render_student(self, src: intake.Source, t: float, sha256: str = "") -> Graded:
        """One frame at phase ``t`` with the assignment's own vertex shader and textures."""
        finish = self._begin(src, sha256)
        vertex = self.assignment.vertex_source()
        with ExitStack() as stack:
            programs, failed = self._build(stack, src, [vertex], finish)
            if failed:
                return failed
            frame = self.renderer.draw(programs[vertex], Case(name=f"t={t:g}", t=t))
        flags = ["nonfinite"] if frame.count_nonfinite() else []
        graded = finish(status=Status.graded, flags=flags, message=Text(N_("rendered at t = %(t)s"), {"t": f"{t:g}"}))
        graded.png = pictures.png_bytes(frame.to_8bit())
        return graded

    # --- scoring -----------------------------------------------------------------------------

    def _score(self, programs: dict[str, moderngl.Program], options: Options, finish,
               known_coverage: bool = False) -> Graded:
        """Score every case's frame, take relief credit back from a render that ignores the
        light, map the case scores to points, and add the frames' findings."""
        render_hash = hashlib.sha256()
        images: dict[str, dict[str, bytes]] = {}
        scored = [self._score_case(ref, frame, options, images, render_hash)
                  for ref, frame in zip(self.references, self._frames(programs, known_coverage))]
        cases = [s.result for s in scored]
        scores, plain, crops = [s.score for s in scored], [s.plain for s in scored], [s.crop8 for s in scored]
        flags = set().union(*(s.flags for s in scored))
        # Relief credit is for relief that is shading: a render that ignores the light gets none.
        unlit = None
        if self.spec.scoring.relief_needs_light and any(a > b for a, b in zip(scores, plain)):
            unlit = self.finder.unlit(programs, crops)
            if unlit:
                scores = plain
                cases = [c.model_copy(update={"score": round(p, 4)}) for c, p in zip(cases, plain)]
        pts, cases = self._points(scores, cases)
        max_score = self.spec.assignment.max_score
        graded = finish(status=Status.graded, score=round(pts, 2), cases=cases, flags=sorted(flags),
                        message=summary_text(pts, max_score, flags))
        graded.result.render_sha256 = render_hash.hexdigest()
        graded.result.findings = self.finder.render_findings(programs, cases, crops, unlit, round(pts, 2) < max_score)
        graded.images = images
        return graded

    def _frames(self, programs: dict[str, moderngl.Program], known_coverage: bool) -> Iterator[Frame]:
        """Each reference's case drawn with the submission, in order; the next case is queued
        before a frame is handed over, so the driver renders it while this one is scored."""
        refs = self.references

        def submit(ref: Reference):
            return self.renderer.submit(programs[self.vertex[ref.case.name]], ref.case, region=ref.region,
                                        coverage=ref.geometry if known_coverage else None)
        pending = submit(refs[0])
        for i in range(len(refs)):
            frame = self.renderer.collect(pending)
            if i + 1 < len(refs):
                pending = submit(refs[i + 1])
            yield frame

    def _score_case(self, ref: Reference, frame: Frame, options: Options, images: dict[str, dict[str, bytes]],
                    render_hash) -> _Scored:
        """One case's score (with relief credit and without), its result, its flags, and its
        pictures added to ``images``."""
        sc = self.spec.scoring
        n_nonfinite = frame.count_nonfinite()
        n_out = int((frame.out_of_range & frame.coverage).sum()) if options.range_check else 0
        rgb8 = frame.to_8bit()
        render_hash.update(rgb8.tobytes())
        render_hash.update(np.packbits(frame.coverage).tobytes())
        with_flip = similarity.lookup(sc.metric).needs_flip or (options.flip and sc.flip and ref.case.visible)
        picture = options.images and ref.case.visible
        flip_error = None
        if with_flip or (picture and options.flip):  # one FLIP map serves the metric and the picture
            flip_error = score.flip_map(ref.prepared.reference, rgb8, ref.prepared.flip_ppd)
        m = score.measure(rgb8, frame.coverage, ref.prepared, with_flip=with_flip, flip_error=flip_error)
        assert ref.prepared.starter_metrics is not None  # prepared with the starter's render
        s = score.case_score(m, ref.prepared.starter_metrics, sc.relief_credit, metric=sc.metric)
        plain = score.case_score(m, ref.prepared.starter_metrics, sc.relief_credit, metric=sc.metric,
                                 relief_allowed=False) if s > 0 else s
        result = CaseResult(name=ref.case.name, visible=ref.case.visible, score=round(s, 4), weight=ref.case.weight,
                            ssim=round(m.ssim, 5), ssim_low=round(m.ssim_low, 5),
                            relief=_r(m.relief), progress=_r(m.progress), flip=_r(m.flip),
                            nonfinite_pixels=n_nonfinite, out_of_range_pixels=n_out, coverage=round(m.coverage, 4),
                            footprint_px=m.footprint_px, excluded_px=m.excluded_px, identical=m.identical)
        if picture:
            images[ref.case.name] = pictures.case_pictures(rgb8, ref.prepared, ref.reference_pictures,
                                                           flip_error if options.flip else None, options.image_format)
        if options.thumbnail and ref.case.visible and "_thumbnail" not in images:
            images["_thumbnail"] = pictures.thumbnails(rgb8, ref.prepared, ref.reference_pictures, options.thumbnail)
        return _Scored(result, s, plain, rgb8, _case_flags(m, frame, n_nonfinite))

    def _points(self, scores: list[float], cases: list[CaseResult]) -> tuple[float, list[CaseResult]]:
        """The grade from the case scores by the spec's ramp, and the cases with their points."""
        g = self.spec.grading
        max_score = self.spec.assignment.max_score
        wts = [ref.case.weight for ref in self.references]
        worth = score.shares(wts, max_score)  # each case's "of Y points", adding up to max_score
        if g.ramp == "case":  # each case's earned part, within its worth, the parts adding up to the grade
            pts, parts = score.case_points(scores, zero_at=g.zero_at, full_at=g.full_at, max_score=max_score, weights=wts)
            return pts, [c.model_copy(update={"points": p, "max_points": m}) for c, p, m in zip(cases, parts, worth)]
        pts = score.points(scores, zero_at=g.zero_at, full_at=g.full_at, max_score=max_score, weights=wts, per_case=False)
        return pts, [c.model_copy(update={"max_points": m}) for c, m in zip(cases, worth)]

    def close(self) -> None:
        self.renderer.release()


@dataclass
class _Scored:
    """One case as :meth:`Grader._score_case` scored it."""

    result: CaseResult
    score: float  # with relief credit
    plain: float  # without relief credit
    crop8: np.ndarray  # the 8-bit render of the case's region
    flags: set[str]


def _case_flags(m: score.CaseMetrics, frame: Frame, n_nonfinite: int) -> set[str]:
    flags = set()
    if n_nonfinite:
        flags.add("nonfinite")
    if m.footprint_px == 0 or not frame.coverage.any():
        flags.add("empty_render")
    elif m.coverage < score.MIN_COVERAGE:
        flags.add("missing_object")
    if m.excluded_px:
        flags.add("reference_nonfinite")
    return flags


def _r(v: float | None) -> float | None:
    return None if v is None else round(v, 4)


def _diag(d: intake.Diagnostic) -> Diagnostic:
    return Diagnostic(line=d.line, severity=d.severity, message=d.message, explanation=d.explanation,
                      candidates=d.candidates)

