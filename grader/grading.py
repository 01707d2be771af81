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

from . import assets as assets_mod
from . import intake, scene, score
from .assignment import Assignment, Case
from .render import BuildError, Frame, Renderer
from .result import CaseResult, Diagnostic, Result, Status

_ENGINE_FILES = ("render.py", "scene.py", "assets.py", "grading.py")
_COVER_ALL = "#version 410 core\nout vec4 fc;\nvoid main() { fc = vec4(1.0); }\n"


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


def _to_float(rgb8: np.ndarray) -> np.ndarray:
    return rgb8.astype(np.float32) / np.float32(255.0)


def _magma_lut() -> np.ndarray:
    """256-entry approximation of matplotlib's magma colour map (black -> purple -> orange -> pale yellow)."""
    stops = np.array([[0, 0, 4], [59, 15, 112], [140, 41, 129], [222, 73, 104], [254, 159, 109], [252, 253, 191]], float)
    x = np.linspace(0, 1, len(stops))
    t = np.linspace(0, 1, 256)
    return np.stack([np.interp(t, x, stops[:, c]) for c in range(3)], axis=-1).round().astype(np.uint8)


_MAGMA = _magma_lut()


def png_bytes(rgb8: np.ndarray) -> bytes:
    return encode(rgb8, "png")


def thumbnail(rgb8: np.ndarray, width: int) -> bytes:
    im = Image.fromarray(rgb8)
    im.thumbnail((width, width), Image.Resampling.LANCZOS)
    buf = io.BytesIO()
    im.save(buf, format="JPEG", quality=85)
    return buf.getvalue()


def palette_png(index8: np.ndarray, palette: np.ndarray) -> bytes:
    """An 8-bit index image with a 256-colour palette, as PNG."""
    im = Image.fromarray(np.ascontiguousarray(index8), mode="L")
    im.putpalette(palette.astype(np.uint8).ravel().tobytes())
    buf = io.BytesIO()
    im.save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def encode(rgb8: np.ndarray, fmt: str) -> bytes:
    buf = io.BytesIO()
    if fmt == "jpeg":
        Image.fromarray(rgb8).save(buf, format="JPEG", quality=92, subsampling=0)
    else:
        Image.fromarray(rgb8).save(buf, format="PNG", compress_level=1)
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
                tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
                np.savez_compressed(tmp, **arrays)
                os.replace(tmp, path)
        sc = self.spec.scoring
        pad = int(3.5 * max(sc.ssim_sigma, sc.highpass_sigma) + 0.5) + 1
        refs = []
        for case in self.spec.cases:
            a = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith(case.name + "/")}
            shape = a["geometry"].shape
            region = score.bbox(a["geometry"], pad, shape) or (slice(0, shape[0]), slice(0, shape[1]))
            prep = score.prepare(a["ref/rgb"][region], a["starter/rgb"][region], a["ref/cov"][region],
                                 a["starter/cov"][region], a["ref/nonfinite"][region] & a["ref/cov"][region],
                                 sigma=sc.ssim_sigma, percentile=sc.ssim_percentile, highpass_sigma=sc.highpass_sigma,
                                 with_flip=sc.metric == "flip")
            refs.append(Reference(case, region, prep, np.ascontiguousarray(a["geometry"][region])))
        return refs

    def _render_references(self) -> dict[str, np.ndarray]:
        arrays = {}
        for case in self.spec.cases:
            # Every fragment a student can write lies inside the geometry the vertex shader
            # rasterises; a fragment shader that writes everything marks it.
            arrays[f"{case.name}/geometry"] = self.render_source(_COVER_ALL, case).coverage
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
            with_flip = sc.metric == "flip" or (options.flip and sc.flip and ref.case.visible)
            m = score.measure(rgb8, frame.coverage, ref.prepared, with_flip=with_flip)
            s = score.case_score(m, ref.prepared.starter_metrics, sc.relief_credit, metric=sc.metric)
            if n_nonfinite:
                flags.add("nonfinite")
            if m.footprint_px == 0 or not frame.coverage.any():
                flags.add("empty_render")
            elif m.coverage < 0.5:
                flags.add("missing_object")
            if m.excluded_px:
                flags.add("reference_nonfinite")
            scores.append(s)
            cases.append(CaseResult(name=ref.case.name, visible=ref.case.visible, score=round(s, 4),
                                    ssim=round(m.ssim, 5), ssim_low=round(m.ssim_low, 5),
                                    relief=_r(m.relief), progress=_r(m.progress), flip=_r(m.flip),
                                    nonfinite_pixels=n_nonfinite, out_of_range_pixels=n_out, coverage=round(m.coverage, 4),
                                    footprint_px=m.footprint_px, excluded_px=m.excluded_px, identical=m.identical))
            if options.images and ref.case.visible:
                images[ref.case.name] = self._images(rgb8, ref, options.flip, options.image_format)
            if options.thumbnail and ref.case.visible and "_thumbnail" not in images:
                key = f"thumbnail-{options.thumbnail}"
                if key not in ref.reference_pictures:
                    ref.reference_pictures[key] = thumbnail(ref.prepared.reference8, options.thumbnail)
                images["_thumbnail"] = {"student": thumbnail(rgb8, options.thumbnail),
                                        "reference": ref.reference_pictures[key]}
        g = self.spec.grading
        pts = score.points(scores, zero_at=g.zero_at, full_at=g.full_at, max_score=self.spec.assignment.max_score)
        graded = finish(status=Status.graded, score=round(pts, 2), cases=cases, flags=sorted(flags),
                        message=_summary(pts, self.spec.assignment.max_score, flags))
        graded.result.render_sha256 = render_hash.hexdigest()
        graded.images = images
        return graded

    def _images(self, crop8: np.ndarray, ref: Reference, flip: bool, fmt: str = "png") -> dict[str, bytes]:
        """Student, reference and difference pictures of the object's box (outside it the frame
        is the clear colour whatever the shader does), in ``fmt``. The difference is NVIDIA
        FLIP's magma map with ``flip``; else the luma difference magnified 4x, as a palette PNG
        on the same colour map (lossless, a few KB, 0.5 ms)."""
        if fmt not in ref.reference_pictures:
            ref.reference_pictures[fmt] = encode(ref.prepared.reference8, fmt)
        if flip:
            import flip_evaluator

            heat, _, _ = flip_evaluator.evaluate(ref.prepared.reference, _to_float(crop8), "LDR",
                                                 applyMagma=True, computeMeanError=False)
            heat8 = np.rint(np.clip(np.asarray(heat), 0, 1) * 255).astype(np.uint8).reshape(crop8.shape)
            diff = encode(heat8, fmt)
        else:
            prep = ref.prepared
            d = score.luma8(crop8) - np.float32(prep.data_range / 2) - prep.reference_lum
            diff = palette_png(cv2.convertScaleAbs(d, alpha=4.0 * 255.0), _MAGMA)
        return {"student": encode(crop8, fmt), "reference": ref.reference_pictures[fmt], "diff": diff}

    def close(self) -> None:
        self.renderer.release()


def _r(v: float | None) -> float | None:
    return None if v is None else round(v, 4)


def _diag(d: intake.Diagnostic) -> Diagnostic:
    return Diagnostic(line=d.line, severity=d.severity, message=d.message)


def _summary(pts: float, max_score: float, flags: set[str]) -> str:
    text = f"{pts:.1f} / {max_score:g}"
    if "nonfinite" in flags:
        text += "; some pixels are NaN or infinite (check normalize() of zero vectors and divisions)"
    if "empty_render" in flags:
        text += "; nothing was drawn"
    return text
