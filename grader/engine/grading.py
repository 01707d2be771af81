"""One submission through render and score, with a warm renderer and cached references.

Runs inside a worker process (it drives :mod:`grader.render`). The parent process only sees
:class:`~grader.result.Result` objects and PNG bytes.
"""

from __future__ import annotations

import hashlib
import io
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import moderngl
import numpy as np
from PIL import Image

from grader.engine import assets as assets_mod
from grader.engine import findings as findings_mod
from grader.engine import intake, scene, similarity
from grader.engine import metrics as score
from grader.engine.assignment import Assignment, Case
from grader.engine.config import cache_dir
from grader.engine.render import BuildError, Frame, Renderer
from grader.engine.result import CaseResult, Diagnostic, Result, Status, summary_text
from grader.fileio import atomic_write
from grader.i18n import N_

_ENGINE_FILES = ("render.py", "scene.py", "assets.py", "grading.py", "findings.py")
_COVER_ALL = "#version 410 core\nout vec4 {out};\nvoid main() {{ {out} = vec4(1.0); }}\n"  # {out}: the fragment output

JPEG_QUALITY = 92  # the service's previews, with 4:4:4 chroma (no subsampling): 2 ms a picture
THUMBNAIL_JPEG_QUALITY = 85  # bulk reports' thumbnails
PNG_COMPRESS_LEVEL = 1  # zlib level of PNG pictures: fast, and difference maps are small anyway
DIFF_GAIN = 4.0  # the luma difference picture magnifies differences this many times


@dataclass
class Options:
    """Per-submission choices that do not change the grade."""

    images: bool = False  # pictures (student, reference, difference) of visible cases
    image_format: str = "png"  # "png" (lossless, 11 ms a picture) or "jpeg" (q92 4:4:4, 2 ms: the service's previews)
    thumbnail: int = 0  # >0: a JPEG of the first visible case, this many pixels wide (bulk reports)
    range_check: bool = False  # count finite values outside [0, 1] (stress runs)
    flip: bool = False  # FLIP mean for visible cases (about 0.2 s a case on a CPU)


@dataclass
class Reference:
    """One case's reference side: where the object can be, and the prepared statistics."""

    case: Case
    region: tuple[slice, slice]  # the geometry's bounding box plus the filter margin
    prepared: score.Prepared
    geometry: np.ndarray  # (h, w) bool: every pixel the geometry covers inside the region
    reference_pictures: dict[str, bytes] = field(default_factory=dict)  # format -> bytes, encoded once
    side: findings_mod.CaseSide | None = None  # the known mistakes' and the light probe's pictures
    probe: Case | None = None  # this case with only the light moved (None: the spec moves no light)


@dataclass
class Graded:
    result: Result
    images: dict[str, dict[str, bytes]] = field(default_factory=dict)
    png: bytes | None = None


# matplotlib's magma colour map (van der Walt and Smith, CC0), 256 entries rounded to 8 bits: the
# map NVIDIA FLIP colours its error maps with, so FLIP and luma difference pictures read alike.
_MAGMA = np.frombuffer(bytes.fromhex(
    "00000401000501010601010802010902020b02020d03030f03031204041405041606051806051a07061c08071e090720"
    "0a08220b09240c09260d0a290e0b2b100b2d110c2f120d31130d34140e36150e38160f3b180f3d19103f1a10421c1044"
    "1d11471e114920114b21114e22115024125325125527125829115a2a115c2c115f2d11612f1163311165331067341069"
    "36106b38106c390f6e3b0f703d0f713f0f72400f74420f75440f764510774710784910784a10794c117a4e117b4f127b"
    "51127c52137c54137d56147d57157e59157e5a167e5c167f5d177f5f187f601880621980641a80651a80671b80681c81"
    "6a1c816b1d816d1d816e1e81701f81721f817320817521817621817822817922827b23827c23827e2482802582812581"
    "8326818426818627818827818928818b29818c29818e2a81902a81912b81932b80942c80962c80982d80992d809b2e7f"
    "9c2e7f9e2f7fa02f7fa1307ea3307ea5317ea6317da8327daa337dab337cad347cae347bb0357bb2357bb3367ab5367a"
    "b73779b83779ba3878bc3978bd3977bf3a77c03a76c23b75c43c75c53c74c73d73c83e73ca3e72cc3f71cd4071cf4070"
    "d0416fd2426fd3436ed5446dd6456cd8456cd9466bdb476adc4869de4968df4a68e04c67e24d66e34e65e44f64e55064"
    "e75263e85362e95462ea5661eb5760ec5860ed5a5fee5b5eef5d5ef05f5ef1605df2625df2645cf3655cf4675cf4695c"
    "f56b5cf66c5cf66e5cf7705cf7725cf8745cf8765cf9785df9795df97b5dfa7d5efa7f5efa815ffb835ffb8560fb8761"
    "fc8961fc8a62fc8c63fc8e64fc9065fd9266fd9467fd9668fd9869fd9a6afd9b6bfe9d6cfe9f6dfea16efea36ffea571"
    "fea772fea973feaa74feac76feae77feb078feb27afeb47bfeb67cfeb77efeb97ffebb81febd82febf84fec185fec287"
    "fec488fec68afec88cfeca8dfecc8ffecd90fecf92fed194fed395fed597fed799fed89afdda9cfddc9efddea0fde0a1"
    "fde2a3fde3a5fde5a7fde7a9fde9aafdebacfcecaefceeb0fcf0b2fcf2b4fcf4b6fcf6b8fcf7b9fcf9bbfcfbbdfcfdbf"
), np.uint8).reshape(256, 3)


def png_bytes(rgb8: np.ndarray) -> bytes:
    return encode(rgb8, "png")


def thumbnail(rgb8: np.ndarray, width: int) -> bytes:
    im = Image.fromarray(rgb8)
    im.thumbnail((width, width), Image.Resampling.LANCZOS)
    buf = io.BytesIO()
    im.save(buf, format="JPEG", quality=THUMBNAIL_JPEG_QUALITY)
    return buf.getvalue()


def palette_png(index8: np.ndarray, palette: np.ndarray) -> bytes:
    """An 8-bit index image with a 256-colour palette, as PNG."""
    im = Image.fromarray(np.ascontiguousarray(index8), mode="L")
    im.putpalette(palette.astype(np.uint8).ravel().tobytes())
    buf = io.BytesIO()
    im.save(buf, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    return buf.getvalue()


def encode(rgb8: np.ndarray, fmt: str) -> bytes:
    buf = io.BytesIO()
    if fmt == "jpeg":
        Image.fromarray(rgb8).save(buf, format="JPEG", quality=JPEG_QUALITY, subsampling=0)
    else:
        Image.fromarray(rgb8).save(buf, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    return buf.getvalue()


class Grader:
    """Warm grading state for one assignment, asset set and render configuration."""

    def __init__(self, assignment: Assignment, asset_set: assets_mod.AssetSet, *,
                 size: tuple[int, int] | None = None, samples: int = 0, use_cache: bool = True, ctx=None):
        self.assignment = assignment
        self.spec = assignment.spec
        self.asset_set = asset_set
        self.renderer = Renderer(assignment, asset_set, size=size, samples=samples, ctx=ctx)
        self.vertex = {c.name: assignment.vertex_source(c) for c in self.spec.cases}
        self.mistakes = self._mistakes()
        self._facts: tuple[set[str], set[str]] | None = None  # what the reference reads (samplers, inputs)
        # seconds the last grade spent on findings (``grader bench``): matching the known
        # mistakes, reading the linked program, the unlit probe's extra draws
        self.timings = {"match": 0.0, "program": 0.0, "probe": 0.0}
        self.references = self._references(use_cache)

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

    def _references(self, use_cache: bool) -> list[Reference]:
        path = cache_dir() / f"{self.assignment.name}-{self.cache_key()}.npz"
        arrays: dict[str, np.ndarray] = {}
        if use_cache and path.is_file():
            try:
                with np.load(path) as data:
                    arrays = {k: data[k] for k in data.files}
            except (OSError, ValueError):
                arrays = {}
        if not arrays:
            arrays = self._render_references()
            arrays.update(self._render_extras(arrays))
            if use_cache:
                path.parent.mkdir(parents=True, exist_ok=True)
                buf = io.BytesIO()
                np.savez_compressed(buf, **arrays)
                atomic_write(path, buf.getvalue())
        sc = self.spec.scoring
        refs = []
        for case in self.spec.cases:
            a = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith(case.name + "/")}
            region = self._region(a["geometry"], case.scale)
            prep = score.prepare(a["ref/rgb"][region], a["starter/rgb"][region], a["ref/cov"][region],
                                 a["starter/cov"][region], a["ref/nonfinite"][region] & a["ref/cov"][region],
                                 sigma=sc.ssim_sigma * case.scale, percentile=sc.ssim_percentile,
                                 highpass_sigma=sc.highpass_sigma * case.scale,
                                 with_flip=similarity.lookup(sc.metric).needs_flip, flip_ppd=self._flip_ppd(case))
            side = findings_mod.CaseSide.of(
                findings_mod.small_luma(a["ref/rgb"][region]), findings_mod.small_mask(a["ref/cov"][region]),
                {m: a[f"mistake/{m}/small"] for m in self.mistakes if f"mistake/{m}/small" in a}, a.get("probe/small"))
            refs.append(Reference(case, region, prep, np.ascontiguousarray(a["geometry"][region]), side=side,
                                  probe=self._probe_case(case)))
        return refs

    def _region(self, geometry: np.ndarray, scale: float = 1.0) -> tuple[slice, slice]:
        """The geometry's bounding box plus the widest filter's reach (filters scale with a pose's ``scale``)."""
        sc = self.spec.scoring
        pad = score.kernel_radius(max(sc.ssim_sigma, sc.highpass_sigma) * scale) + 1
        shape = geometry.shape
        return score.bbox(geometry, pad, shape) or (slice(0, shape[0]), slice(0, shape[1]))

    def _mistakes(self) -> dict[str, findings_mod.Mistake]:
        """Every known-bad calibration shader, by id (its file's stem without ``bNN_``)."""
        out = {}
        for band in self.assignment.calibration.shaders:
            path = self.assignment.folder / "calibration" / band.file
            if band.file.startswith("bad/") and path.is_file():
                mid = findings_mod.mistake_id(Path(band.file).stem)
                out[mid] = findings_mod.Mistake(mid, band.hint or band.why, band.hint_ja, band.unlit)
        return out

    def _probe_case(self, case: Case) -> Case | None:
        """``case`` with only the light moved: every vector-valued case uniform (a direction,
        as the specs use them) set to the first other case's value, or back to its initializer
        where ``case`` sets it. None when no case moves one."""
        moved: dict = {}
        for c in self.spec.cases:
            for name, value in c.uniforms.items():
                if isinstance(value, list):
                    moved.setdefault(name, value)
        if not moved:
            return None
        uniforms = dict(case.uniforms)
        for name, value in moved.items():
            if name in uniforms:
                del uniforms[name]
            else:
                uniforms[name] = value
        return case.model_copy(update={"uniforms": uniforms})

    def _render_extras(self, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Each known mistake's render of every case, and the reference's under the probe light,
        as the comparison's low-res luma of the case's crop (:func:`findings.small`)."""
        out = {}
        jobs = [(f"mistake/{m}", (self.assignment.folder / "calibration" / b.file).read_text(encoding="utf-8"), False)
                for b in self.assignment.calibration.shaders
                if (m := findings_mod.mistake_id(Path(b.file).stem)) in self.mistakes and b.file.startswith("bad/")]
        jobs.append(("probe", self.assignment.read(self.spec.shaders.reference), True))
        for key, text, probe in jobs:
            programs = {}
            try:
                for case in self.spec.cases:
                    drawn = self._probe_case(case) if probe else case
                    if drawn is None:
                        continue
                    vs = self.vertex[case.name]
                    if vs not in programs:
                        programs[vs] = self.renderer.build(text, vs)
                    region = self._region(arrays[f"{case.name}/geometry"], case.scale)
                    frame = self.renderer.draw(programs[vs], drawn, region=region)
                    out[f"{case.name}/{key}/small"] = findings_mod.small_luma(frame.to_8bit())
            except BuildError:  # a calibration shader that no longer builds is no known mistake
                continue
            finally:
                for prog in programs.values():
                    self.renderer.forget(prog)
                    prog.release()
        return out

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
        program = self.renderer.build(fragment, self.assignment.vertex_source(case))
        try:
            return self.renderer.draw(program, case, jitter_rad)
        finally:
            self.renderer.forget(program)
            program.release()

    # --- grading -----------------------------------------------------------------------------

    def _begin(self, src: intake.Source, sha256: str):
        start = time.perf_counter()
        base = dict(assignment=self.assignment.name, max_score=self.spec.assignment.max_score,
                    assets=self.asset_set.kind, renderer=self.renderer.renderer_string,
                    source_sha256=sha256, notes=list(src.notes))

        def finish(**kw) -> Graded:
            return Graded(Result(**base, **kw, elapsed_s=round(time.perf_counter() - start, 4)))
        return finish

    def _build(self, src: intake.Source, vertex_sources, finish):
        """Programs keyed by vertex source, or a finished :class:`Graded` with the build errors."""
        problems = intake.check_interface(src, self.assignment.vertex_source())
        if problems:
            return None, finish(status=Status.link_error, diagnostics=[_diag(p) for p in problems],
                                message=N_("%(problem)s (this links on some drivers but not on NVIDIA or AMD)")
                                % {"problem": problems[0]})
        programs = {}
        for vs in dict.fromkeys(vertex_sources):
            try:
                programs[vs] = self.renderer.build(src.compile_text, vs)
            except BuildError as err:
                for prog in programs.values():
                    prog.release()
                student_stage = err.stage in (None, "fragment")
                diags = intake.parse_log(err.log, src.line_offset if student_stage else 0,
                                         src.text if student_stage else None)
                status = Status.link_error if err.kind == "link" else Status.compile_error
                return None, finish(status=status, diagnostics=[_diag(d) for d in diags],
                                    message=str(diags[0]) if diags else N_("the shader did not build"))
        return programs, None

    def grade(self, src: intake.Source, options: Options | None = None, sha256: str = "") -> Graded:
        """Build, render every case and score one submission."""
        finish = self._begin(src, sha256)
        self.timings = dict.fromkeys(self.timings, 0.0)
        programs, failed = self._build(src, self.vertex.values(), finish)
        if failed:
            return failed
        # Without self-occlusion and without a way to drop fragments, coverage is the geometry's
        # and the draws skip the depth buffer.
        known_coverage = scene.occlusion_free(self.spec) and not src.may_drop_fragments
        try:
            graded = self._score(programs, options or Options(), finish, known_coverage)
            r = graded.result
            if r.score < r.max_score:  # what the linked program reads and declares
                t0 = time.perf_counter()
                r.findings += self._program_findings(src, programs[self.assignment.vertex_source()])
                self.timings["program"] = time.perf_counter() - t0
            return graded
        finally:
            for prog in programs.values():
                self.renderer.forget(prog)
                prog.release()

    # --- what the program reads --------------------------------------------------------------

    def _reads(self, fragment: str, program) -> tuple[set[str], set[str] | None]:
        """The samplers ``program`` samples and the vertex outputs ``fragment`` reads (None
        when the probe program does not build)."""
        samplers = {t.sampler for t in self.spec.textures if t.sampler in set(program)}
        probe = findings_mod.probe_vertex(self.assignment.vertex_source())
        if probe is None:
            return samplers, None
        try:
            prog = self.renderer.build(fragment, probe)
        except BuildError:
            return samplers, None
        try:
            return samplers, findings_mod.read_inputs(prog)
        finally:
            prog.release()

    def _reference_reads(self) -> tuple[set[str], set[str]]:
        if self._facts is None:
            text = self.assignment.read(self.spec.shaders.reference)
            prog = self.renderer.build(text, self.assignment.vertex_source())
            try:
                samplers, inputs = self._reads(text, prog)
            finally:
                prog.release()
            self._facts = (samplers, inputs or set())
        return self._facts

    def _program_findings(self, src: intake.Source, program) -> list[findings_mod.Finding]:
        """Inputs the reference reads and this program never does; uniforms it declares that
        the course program never sets (and that have no initializer)."""
        ref_samplers, ref_inputs = self._reference_reads()
        samplers, inputs = self._reads(src.compile_text, program)
        every = [c.name for c in self.spec.cases if c.visible]
        hidden = len(self.spec.cases) - len(every)
        out = []
        for tex in self.spec.textures:
            if tex.sampler in ref_samplers and tex.sampler not in samplers:
                out.append(findings_mod.finding("unread_input", findings_mod.unread_texture_text(tex.kind),
                                                {"name": tex.sampler}, cases=every, hidden=hidden))
        for name in sorted(ref_inputs - (inputs if inputs is not None else ref_inputs)):
            out.append(findings_mod.finding("unread_input", findings_mod.UNREAD_INPUT, {"name": name},
                                            cases=every, hidden=hidden))
        known = set(self.spec.uniforms) | {t.sampler for t in self.spec.textures}
        known |= {n for c in self.spec.cases for n in c.uniforms}
        for vs in set(self.vertex.values()):
            known |= findings_mod.declared_uniforms(vs)
        unit0 = next((t.sampler for t in self.spec.textures if t.unit == 0), None)
        for name in sorted(set(program)):
            member = program[name]
            if name in known or name.startswith("gl_") or not isinstance(member, moderngl.Uniform):
                continue
            if any(member.read()):  # an initializer gave it a value
                continue
            if findings_mod.is_sampler(member):
                key, params = ((findings_mod.UNSET_SAMPLER, {"name": name, "texture": unit0}) if unit0 else
                               (findings_mod.UNSET_SAMPLER_EMPTY, {"name": name}))
            else:
                key, params = findings_mod.UNSET_VALUE, {"name": name}
            out.append(findings_mod.finding("unset_uniform", key, params, cases=every, hidden=hidden))
        return out

    def render_student(self, src: intake.Source, t: float, sha256: str = "") -> Graded:
        """One frame at phase ``t`` with the assignment's own vertex shader and textures."""
        finish = self._begin(src, sha256)
        vertex = self.assignment.vertex_source()
        programs, failed = self._build(src, [vertex], finish)
        if failed:
            return failed
        case = Case(name=f"t={t:g}", t=t)
        try:
            frame = self.renderer.draw(programs[vertex], case)
        finally:
            self.renderer.forget(programs[vertex])
            programs[vertex].release()
        flags = ["nonfinite"] if frame.count_nonfinite() else []
        graded = finish(status=Status.graded, flags=flags, message=N_("rendered at t = %(t)s") % {"t": f"{t:g}"})
        graded.png = png_bytes(frame.to_8bit())
        return graded

    def _score(self, programs, options: Options, finish, known_coverage: bool = False) -> Graded:
        sc = self.spec.scoring
        cases, scores, flags, images = [], [], set(), {}
        plain, crops = [], []  # each case's score without relief credit, and its 8-bit crop
        render_hash = hashlib.sha256()
        refs = self.references
        metric_flip = similarity.lookup(sc.metric).needs_flip

        def submit(ref: Reference):
            return self.renderer.submit(programs[self.vertex[ref.case.name]], ref.case, region=ref.region,
                                        coverage=ref.geometry if known_coverage else None)
        pending = submit(refs[0])
        for i, ref in enumerate(refs):
            frame = self.renderer.collect(pending)
            if i + 1 < len(refs):  # the driver renders the next case while this one is scored
                pending = submit(refs[i + 1])
            n_nonfinite = frame.count_nonfinite()
            n_out = int((frame.out_of_range & frame.coverage).sum()) if options.range_check else 0
            rgb8 = frame.to_8bit()
            render_hash.update(rgb8.tobytes())
            render_hash.update(np.packbits(frame.coverage).tobytes())
            with_flip = metric_flip or (options.flip and sc.flip and ref.case.visible)
            picture = options.images and ref.case.visible
            flip_error = None
            if with_flip or (picture and options.flip):  # one FLIP map serves the metric and the picture
                flip_error = score.flip_map(ref.prepared.reference, rgb8, ref.prepared.flip_ppd)
            m = score.measure(rgb8, frame.coverage, ref.prepared, with_flip=with_flip, flip_error=flip_error)
            s = score.case_score(m, ref.prepared.starter_metrics, sc.relief_credit, metric=sc.metric)
            plain.append(score.case_score(m, ref.prepared.starter_metrics, sc.relief_credit, metric=sc.metric,
                                          relief_allowed=False) if s > 0 else s)
            crops.append(rgb8)
            if n_nonfinite:
                flags.add("nonfinite")
            if m.footprint_px == 0 or not frame.coverage.any():
                flags.add("empty_render")
            elif m.coverage < score.MIN_COVERAGE:
                flags.add("missing_object")
            if m.excluded_px:
                flags.add("reference_nonfinite")
            scores.append(s)
            cases.append(CaseResult(name=ref.case.name, visible=ref.case.visible, score=round(s, 4), weight=ref.case.weight,
                                    ssim=round(m.ssim, 5), ssim_low=round(m.ssim_low, 5),
                                    relief=_r(m.relief), progress=_r(m.progress), flip=_r(m.flip),
                                    nonfinite_pixels=n_nonfinite, out_of_range_pixels=n_out, coverage=round(m.coverage, 4),
                                    footprint_px=m.footprint_px, excluded_px=m.excluded_px, identical=m.identical))
            if picture:
                images[ref.case.name] = self._images(rgb8, ref, flip_error if options.flip else None,
                                                     options.image_format)
            if options.thumbnail and ref.case.visible and "_thumbnail" not in images:
                key = f"thumbnail-{options.thumbnail}"
                if key not in ref.reference_pictures:
                    ref.reference_pictures[key] = thumbnail(ref.prepared.reference8, options.thumbnail)
                images["_thumbnail"] = {"student": thumbnail(rgb8, options.thumbnail),
                                        "reference": ref.reference_pictures[key]}
        # Relief credit is for relief that is shading: a render that ignores the light gets none.
        unlit = None
        if sc.relief_needs_light and any(a > b for a, b in zip(scores, plain)):
            unlit = self._unlit(programs, crops)
            if unlit:
                scores = plain
                cases = [c.model_copy(update={"score": round(p, 4)}) for c, p in zip(cases, plain)]
        g = self.spec.grading
        max_score = self.spec.assignment.max_score
        wts = [ref.case.weight for ref in refs]
        worth = score.shares(wts, max_score)  # each case's "of Y points", adding up to max_score
        if g.ramp == "case":  # each case's earned part, within its worth, the parts adding up to the grade
            pts, parts = score.case_points(scores, zero_at=g.zero_at, full_at=g.full_at, max_score=max_score, weights=wts)
            cases = [c.model_copy(update={"points": p, "max_points": m}) for c, p, m in zip(cases, parts, worth)]
        else:
            pts = score.points(scores, zero_at=g.zero_at, full_at=g.full_at, max_score=max_score, weights=wts, per_case=False)
            cases = [c.model_copy(update={"max_points": m}) for c, m in zip(cases, worth)]
        graded = finish(status=Status.graded, score=round(pts, 2), cases=cases, flags=sorted(flags),
                        message=summary_text(pts, max_score, flags))
        graded.result.render_sha256 = render_hash.hexdigest()
        graded.result.findings = self._render_findings(programs, cases, crops, unlit, round(pts, 2) < max_score)
        graded.images = images
        return graded

    def _unlit(self, programs, crops: list[np.ndarray]) -> bool | None:
        """Whether the renders stay put when only the light moves: each case drawn again with
        its probe's uniforms, until one moves (a lit shader stops after one or two draws; a
        shader with a fixed light moves where its highlight does). None without a probe."""
        t0 = time.perf_counter()
        try:
            return self._probe(programs, crops)
        finally:
            self.timings["probe"] += time.perf_counter() - t0

    def _probe(self, programs, crops: list[np.ndarray]) -> bool | None:
        probed = False
        for ref, crop8 in zip(self.references, crops):
            if ref.probe is None or ref.side is None or ref.side.reference_change is None:
                continue
            probed = True
            frame = self.renderer.draw(programs[self.vertex[ref.case.name]], ref.probe, region=ref.region)
            student = findings_mod.small_luma(crop8)
            if findings_mod.light_changed(student, findings_mod.small_luma(frame.to_8bit()), ref.side):
                return False
        return True if probed else None

    def _render_findings(self, programs, cases: list[CaseResult], crops: list[np.ndarray],
                         unlit: bool | None, below_full: bool) -> list[findings_mod.Finding]:
        """Findings from the frames: values out of range, and for a submission below full marks
        the known mistake its renders look like, and whether they ignore the light."""
        visible = {c.name: c.visible for c in cases}
        out = []
        for kind, key, attr in (("nonfinite", findings_mod.NONFINITE, "nonfinite_pixels"),
                                ("out_of_range", findings_mod.OUT_OF_RANGE, "out_of_range_pixels")):
            shown, hidden = findings_mod.split_cases([c.name for c in cases if getattr(c, attr)], visible)
            if shown or hidden:
                out.append(findings_mod.finding(kind, key, cases=shown, hidden=hidden))
        if below_full and self.mistakes and all(r.side is not None for r in self.references):
            refs = self.references
            t0 = time.perf_counter()
            smalls = [findings_mod.small_luma(c) for c in crops]
            found = findings_mod.match(smalls, [r.side for r in refs], [r.case.name for r in refs])
            self.timings["match"] = time.perf_counter() - t0
            if found is not None:
                mistake = self.mistakes[found.mistake]
                shown, hidden = findings_mod.split_cases(found.cases, visible)
                out.insert(0, findings_mod.finding("known_mistake", "", mistake=mistake.id, cases=shown, hidden=hidden,
                                                   message=mistake.hint, message_ja=mistake.hint_ja or None))
                if mistake.unlit and unlit is None:
                    unlit = self._unlit(programs, crops)
        if unlit:
            unlit_cases = [r.case.name for r in self.references if r.probe is not None]
            shown, hidden = findings_mod.split_cases(unlit_cases, visible)
            out.append(findings_mod.finding("unlit", findings_mod.UNLIT, cases=shown, hidden=hidden))
        return out

    def _images(self, crop8: np.ndarray, ref: Reference, flip_error: np.ndarray | None,
                fmt: str = "png") -> dict[str, bytes]:
        """Student, reference and difference pictures of the object's box (outside it the frame
        is the clear colour whatever the shader does), in ``fmt``. The difference is a palette
        PNG on the magma map (lossless, a few KB): of NVIDIA FLIP's per-pixel error where
        ``flip_error`` is given (the map the metric used), else of the luma difference
        magnified 4x."""
        if fmt not in ref.reference_pictures:
            ref.reference_pictures[fmt] = encode(ref.prepared.reference8, fmt)
        if flip_error is not None:  # FLIP's own picture: its magma map at round(255 x error)
            diff = palette_png(np.floor(np.clip(flip_error, 0, 1) * 255 + 0.5).astype(np.uint8), _MAGMA)
        else:
            prep = ref.prepared
            d = score.luma8(crop8) - np.float32(prep.data_range / 2) - prep.reference_lum
            diff = palette_png(cv2.convertScaleAbs(d, alpha=DIFF_GAIN * 255.0), _MAGMA)
        return {"student": encode(crop8, fmt), "reference": ref.reference_pictures[fmt], "diff": diff}

    def close(self) -> None:
        self.renderer.release()


def _r(v: float | None) -> float | None:
    return None if v is None else round(v, 4)


def _diag(d: intake.Diagnostic) -> Diagnostic:
    return Diagnostic(line=d.line, severity=d.severity, message=d.message)

