"""One submission through render and score, with a warm renderer and cached references.

Runs inside a worker process (it drives :mod:`grader.render`). The parent process only sees
:class:`~grader.result.Result` objects and PNG bytes.
"""

from __future__ import annotations

import hashlib
import io
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from grader.engine import assets as assets_mod
from grader.engine import intake, scene, similarity
from grader.engine import metrics as score
from grader.engine.assignment import Assignment, Case
from grader.engine.render import BuildError, Frame, Renderer
from grader.engine.result import CaseResult, Diagnostic, Result, Status, summary_text
from grader.fileio import atomic_write

_ENGINE_FILES = ("render.py", "scene.py", "assets.py", "grading.py")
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


@dataclass
class Graded:
    result: Result
    images: dict[str, dict[str, bytes]] = field(default_factory=dict)
    png: bytes | None = None


def cache_dir() -> Path:
    return Path(os.environ.get("GRADER_CACHE") or Path.home() / ".cache" / "glsl-grader")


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
            if use_cache:
                path.parent.mkdir(parents=True, exist_ok=True)
                buf = io.BytesIO()
                np.savez_compressed(buf, **arrays)
                atomic_write(path, buf.getvalue())
        sc = self.spec.scoring
        pad = score.kernel_radius(max(sc.ssim_sigma, sc.highpass_sigma)) + 1  # the widest filter's reach
        refs = []
        for case in self.spec.cases:
            a = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith(case.name + "/")}
            shape = a["geometry"].shape
            region = score.bbox(a["geometry"], pad, shape) or (slice(0, shape[0]), slice(0, shape[1]))
            prep = score.prepare(a["ref/rgb"][region], a["starter/rgb"][region], a["ref/cov"][region],
                                 a["starter/cov"][region], a["ref/nonfinite"][region] & a["ref/cov"][region],
                                 sigma=sc.ssim_sigma, percentile=sc.ssim_percentile, highpass_sigma=sc.highpass_sigma,
                                 with_flip=similarity.lookup(sc.metric).needs_flip)
            refs.append(Reference(case, region, prep, np.ascontiguousarray(a["geometry"][region])))
        return refs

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
                                message=f"{problems[0]} (this links on some drivers but not on NVIDIA or AMD)")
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
                                    message=str(diags[0]) if diags else "the shader did not build")
        return programs, None

    def grade(self, src: intake.Source, options: Options | None = None, sha256: str = "") -> Graded:
        """Build, render every case and score one submission."""
        finish = self._begin(src, sha256)
        programs, failed = self._build(src, self.vertex.values(), finish)
        if failed:
            return failed
        # Without self-occlusion and without a way to drop fragments, coverage is the geometry's
        # and the draws skip the depth buffer.
        known_coverage = scene.occlusion_free(self.spec) and not src.may_drop_fragments
        try:
            return self._score(programs, options or Options(), finish, known_coverage)
        finally:
            for prog in programs.values():
                self.renderer.forget(prog)
                prog.release()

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
        graded = finish(status=Status.graded, flags=flags, message=f"rendered at t = {t:g}")
        graded.png = png_bytes(frame.to_8bit())
        return graded

    def _score(self, programs, options: Options, finish, known_coverage: bool = False) -> Graded:
        sc = self.spec.scoring
        cases, scores, flags, images = [], [], set(), {}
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
                flip_error = score.flip_map(ref.prepared.reference, rgb8)
            m = score.measure(rgb8, frame.coverage, ref.prepared, with_flip=with_flip, flip_error=flip_error)
            s = score.case_score(m, ref.prepared.starter_metrics, sc.relief_credit, metric=sc.metric)
            if n_nonfinite:
                flags.add("nonfinite")
            if m.footprint_px == 0 or not frame.coverage.any():
                flags.add("empty_render")
            elif m.coverage < score.MIN_COVERAGE:
                flags.add("missing_object")
            if m.excluded_px:
                flags.add("reference_nonfinite")
            scores.append(s)
            cases.append(CaseResult(name=ref.case.name, visible=ref.case.visible, score=round(s, 4),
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
        g = self.spec.grading
        pts = score.points(scores, zero_at=g.zero_at, full_at=g.full_at, max_score=self.spec.assignment.max_score)
        graded = finish(status=Status.graded, score=round(pts, 2), cases=cases, flags=sorted(flags),
                        message=summary_text(pts, self.spec.assignment.max_score, flags))
        graded.result.render_sha256 = render_hash.hexdigest()
        graded.images = images
        return graded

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

