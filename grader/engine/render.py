"""GL side of the engine: headless EGL context, program build, drawing a case, read-back.

Only worker processes import this module (the parent of a pool never touches GL). A
:class:`Renderer` owns one context and creates only what the assignment and the linked program
use: vertex buffers for active attributes, the textures the assignment names (each bound to its
unit before every draw, whatever the program samples), uniforms that exist.
Frames are drawn into an RGBA32F target so NaN and Inf survive to the read-back.
"""

from __future__ import annotations

import ctypes
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property
from typing import cast

import cv2
import moderngl
import numpy as np

from grader.engine import assets as assets_mod
from grader.engine import scene
from grader.engine.assignment import Assignment, Case

_STAGE_RE = re.compile(r"^(vertex_shader|fragment_shader|geometry_shader|tess_control_shader|tess_evaluation_shader)\s*$", re.M)


_INCLUDE_RE = re.compile(r"^\s*#\s*include\b")


class BuildError(Exception):
    """A program failed to compile or link. ``stage`` is the shader stage named by the driver."""

    def __init__(self, kind: str, log: str, stage: str | None):
        super().__init__(log)
        self.kind = kind  # "compile" or "link"
        self.log = log
        self.stage = stage


@dataclass
class Frame:
    """One rendered case: float RGBA as read back (bottom row first) and the object's coverage
    (top row first). ``rgb`` is the top-row-first view the rest of the engine uses."""

    raw: np.ndarray  # (H, W, 4) float32, bottom row first, may hold NaN/Inf
    coverage: np.ndarray  # (H, W) bool: a fragment was written

    @property
    def rgb(self) -> np.ndarray:
        return self.raw[::-1, :, :3]

    @cached_property
    def all_finite(self) -> bool:
        """No NaN or Inf anywhere (a finite sum of all channels proves it; one pass, once)."""
        return bool(np.isfinite(self.raw.sum(dtype=np.float32)))

    @property
    def nonfinite(self) -> np.ndarray:
        # a NaN or Inf in any channel makes the channel sum non-finite (Inf - Inf is NaN)
        rgb = self.rgb
        return ~np.isfinite(rgb[..., 0] + rgb[..., 1] + rgb[..., 2])

    def count_nonfinite(self) -> int:
        """Covered pixels with a NaN or Inf in R, G or B."""
        if self.all_finite:
            return 0
        return int(np.count_nonzero(self.nonfinite & self.coverage))

    @property
    def out_of_range(self) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return ((self.rgb < 0.0) | (self.rgb > 1.0)).any(axis=-1) & ~self.nonfinite

    def to_8bit(self) -> np.ndarray:
        """RGB uint8 as the course's window shows it: clamp to [0, 1], round half to even;
        NaN shows black, +Inf white."""
        h, w = self.coverage.shape
        if self.all_finite:  # one saturating multiply (OpenCV rounds half to even, as np.rint does)
            rgba8 = cv2.multiply(self.raw.reshape(h, w * 4), 255.0, dtype=cv2.CV_8U).reshape(h, w, 4)
            return cv2.flip(cv2.cvtColor(rgba8, cv2.COLOR_RGBA2RGB), 0)  # far cheaper than numpy's strided copy
        rgb = np.clip(self.rgb, 0.0, 1.0)  # +Inf -> 1, -Inf -> 0; NaN stays NaN
        rgb = np.where(np.isnan(rgb), np.float32(0.0), rgb)
        return np.rint(rgb * np.float32(255.0)).astype(np.uint8)


GL_VERSION = 410  # OpenGL 4.1 core profile, the version the course's shaders declare (#version 410 core)


def _pair(values) -> tuple[int, int]:
    """A width and height as the two ints GL takes."""
    w, h = values
    return (int(w), int(h))


def _uniform(program: moderngl.Program, name: str) -> moderngl.Uniform:
    """``program[name]`` as the uniform it is here (moderngl types members as any kind)."""
    return cast(moderngl.Uniform, program[name])


def create_context() -> moderngl.Context:
    """A headless EGL context (Mesa llvmpipe on CPU hosts, the vendor's EGL on GPU hosts)."""
    return moderngl.create_context(standalone=True, backend="egl", require=GL_VERSION)  # type: ignore[arg-type]  # the stub types backend as a dict


class Renderer:
    """Draws an assignment's cases with one warm context."""

    def __init__(self, assignment: Assignment, asset_set: assets_mod.AssetSet,
                 size: tuple[int, int] | None = None, samples: int = 0,
                 ctx: moderngl.Context | None = None):
        self.assignment = assignment
        self.spec = assignment.spec
        self.asset_set = asset_set
        self.size: tuple[int, int] = _pair(size or self.spec.render.size)
        self.samples = samples
        self.ctx = ctx or create_context()
        self.mesh = scene.build_mesh(self.spec.mesh)
        self._buffers: dict[str, moderngl.Buffer] = {}
        self._textures: dict[tuple[str, str | None], moderngl.Texture | moderngl.TextureCube] = {}
        self._index = self.ctx.buffer(self.mesh.indices.tobytes())
        # texture-space cases draw at their own size, into the corner of one framebuffer
        self._atlas_sizes = {c.name: self._atlas_size(c) for c in self.spec.cases if c.is_atlas}
        self._fb_size = _pair([max([self.size[i], *(s[i] for s in self._atlas_sizes.values())]) for i in (0, 1)])
        probe = self.spec.probe  # the measurement's cases set the light as a case uniform
        self._case_uniform_names = sorted({n for c in self.spec.cases for n in c.uniforms} | ({probe.light} if probe else set()))
        self._initial_uniforms: dict[int, dict] = {}
        # (unit, is cube map) of every texture the spec names; the context's record of bound units
        # learns them (and moderngl's creation unit) once, here, not on every draw
        self._wanted_units = {(tex.unit, tex.is_cube) for tex in self.spec.textures}
        _touched_units(self.ctx).update({unit for unit, _ in self._wanted_units} | {self.ctx.default_texture_unit})
        self._vaos: dict[int, moderngl.VertexArray] = {}  # program glo -> its vertex array
        self._square_vaos: dict[int, moderngl.VertexArray] = {}  # program glo -> the measurement's square (draw_square)
        self._square: dict[str, moderngl.Buffer] = {}
        self._matrices: dict[tuple, dict[str, bytes]] = {}
        self._fbo, self._resolve = self._framebuffers()
        self._color_only: moderngl.Framebuffer | None = None  # framebuffer without depth, for draws whose coverage is known

    @property
    def renderer_string(self) -> str:
        info = self.ctx.info
        return f"{info['GL_RENDERER']} | {info['GL_VERSION']}"

    def _atlas_size(self, case: Case) -> tuple[int, int]:
        """An atlas case's render size: declared, or the first 2-D texture's resolution (one
        fragment per texel)."""
        if case.size is not None:
            return _pair(case.size)
        tex = next((t for t in self.spec.textures if not t.is_cube), None)
        if tex is None:
            raise ValueError(f"atlas case {case.name!r} needs size: the assignment has no 2-D texture")
        h, w = assets_mod.texture_pixels(self.asset_set, tex).shape[:2]
        return (w, h)

    def case_size(self, case: Case) -> tuple[int, int]:
        """The frame size ``case`` is drawn at: the renderer's (times a pose's ``scale``), or an
        atlas case's own."""
        if not case.is_atlas:
            if case.scale == 1.0:
                return self.size
            return (max(round(self.size[0] * case.scale), 16), max(round(self.size[1] * case.scale), 16))
        size = self._atlas_sizes.get(case.name)
        return size if size is not None else self._atlas_size(case)

    # --- resources, created on first use -------------------------------------------------------

    def _framebuffers(self):
        size = self._fb_size
        color = self.ctx.renderbuffer(size, 4, dtype="f4", samples=self.samples)
        depth = self.ctx.depth_renderbuffer(size, samples=self.samples)
        fbo = self.ctx.framebuffer([color], depth)
        self._attachments = [color, depth]
        resolve = None
        if self.samples:
            rcolor = self.ctx.renderbuffer(size, 4, dtype="f4")
            rdepth = self.ctx.depth_renderbuffer(size)
            resolve = self.ctx.framebuffer([rcolor], rdepth)
            self._attachments += [rcolor, rdepth]
        return fbo, resolve

    def _colour_framebuffer(self) -> moderngl.Framebuffer:
        if self._color_only is None:
            self._color_only = self.ctx.framebuffer([self._attachments[0]])
            # Alpha is never graded. Leaving it unwritten also keeps llvmpipe from compiling a
            # second, whole-tile variant of every new shader (it does for fully opaque
            # colour writes): one compile less per never-seen shader, at no cost per draw.
            self._color_only.color_mask = (True, True, True, False)
        return self._color_only

    def _buffer(self, semantic: str) -> moderngl.Buffer:
        if semantic not in self._buffers:
            self._buffers[semantic] = self.ctx.buffer(self.mesh.attribute(semantic).tobytes())
        return self._buffers[semantic]

    def _texture(self, sampler: str, case: Case) -> moderngl.Texture | moderngl.TextureCube:
        tex = self.assignment.texture(sampler)
        override = case.textures.get(sampler)
        key = (sampler, override.model_dump_json() if override else None)
        if key not in self._textures and tex.is_cube:  # the normalization cube map: built, not loaded
            n = tex.face_size
            assert n is not None  # the spec requires face_size for a cube map
            gl_cube = self.ctx.texture_cube((n, n), 3, assets_mod.normalization_cube(n).tobytes())
            filt = moderngl.LINEAR if tex.filter == "linear" else moderngl.NEAREST
            gl_cube.filter = (filt, filt)
            gl_cube.use(location=tex.unit)
            _wrap_bound_cube(tex.wrap)  # moderngl sets no wrap on cube maps (and enables seamless filtering)
            self._textures[key] = gl_cube
        if key not in self._textures:
            pixels = assets_mod.texture_pixels(self.asset_set, tex, override)
            h, w = pixels.shape[:2]
            gl_tex = self.ctx.texture((w, h), 4, np.ascontiguousarray(pixels).tobytes())
            filt = moderngl.LINEAR if tex.filter == "linear" else moderngl.NEAREST
            gl_tex.filter = (filt, filt)
            gl_tex.repeat_x = gl_tex.repeat_y = tex.wrap != "clamp_to_edge"
            if tex.wrap == "mirrored_repeat":  # moderngl knows repeat and clamp only
                gl_tex.use(location=tex.unit)
                _mirror_bound_texture()
            self._textures[key] = gl_tex
        return self._textures[key]

    # --- programs ----------------------------------------------------------------------------

    def build(self, fragment_source: str, vertex_source: str) -> moderngl.Program:
        """Compile and link; raise :class:`BuildError` with the driver's log on failure."""
        try:
            return self.ctx.program(vertex_shader=vertex_source, fragment_shader=fragment_source,
                                    fragment_outputs={self.spec.render.fragment_output: 0})
        except moderngl.Error as exc:
            log = str(exc)
            kind = "link" if "Linker" in log or "link" in log.split("\n", 1)[0].lower() else "compile"
            stage = _STAGE_RE.search(log)
            return_stage = stage.group(1).replace("_shader", "") if stage else None
            raise BuildError(kind, log, return_stage) from None
        except KeyError as exc:  # moderngl resolves `#include "x"` itself (Context.includes), and we give it none
            line = next((k for k, text in enumerate(fragment_source.split("\n"), 1) if _INCLUDE_RE.match(text)), 1)
            raise BuildError("compile", f"0:{line}(1): error: {exc.args[0] if exc.args else '#include'}: the grader "
                                        "compiles your one file, so #include is not available", "fragment") from None

    @contextmanager
    def program(self, fragment_source: str, vertex_source: str) -> Iterator[moderngl.Program]:
        """:meth:`build` a program for the block, then :meth:`forget` and release it. GL objects
        live until released by hand, and the driver may give a released program's id to the next
        one, so what the renderer keeps by that id goes with it. Raises :class:`BuildError`."""
        program = self.build(fragment_source, vertex_source)
        try:
            yield program
        finally:
            self.forget(program)
            program.release()

    def draw(self, program: moderngl.Program, case: Case, jitter_rad: float = 0.0,
             region: tuple[slice, slice] | None = None) -> Frame:
        """Draw one case with ``program`` and read it back (only ``region``, rows and columns
        counted from the top-left, when given)."""
        return self.collect(self.submit(program, case, jitter_rad, region))

    def submit(self, program: moderngl.Program, case: Case, jitter_rad: float = 0.0,
               region: tuple[slice, slice] | None = None, coverage: np.ndarray | None = None) -> _Pending:
        """Queue one case's draw and flush, so the driver renders while the caller works;
        :meth:`collect` reads it back. One pending draw at a time.

        ``coverage`` (the region's coverage, known in advance) says the draw needs no depth
        buffer: the scene has no self-occlusion (see :func:`grader.engine.scene.occlusion_free`) and
        the program cannot drop fragments, so the depth test could never reject a fragment and
        coverage is the geometry's. Only multisampled renderers ignore it."""
        ctx = self.ctx
        members = set(program)
        self._set_inputs(program, members, case, self._case_matrices(case, jitter_rad))
        vao = self._vertex_array(program, members)
        size = self.case_size(case)
        width, height = size
        rows, cols = region or (slice(0, height), slice(0, width))
        viewport = (int(cols.start), int(height - rows.stop), int(cols.stop - cols.start), int(rows.stop - rows.start))
        depth = coverage is None or self.samples > 0
        (self._fbo if depth else self._colour_framebuffer()).use()
        ctx.viewport = (0, 0, *size)
        ctx.scissor = viewport  # nothing outside the region is read: neither clear nor shade it
        self._clear_and_set_state(depth, case.is_atlas)
        vao.render(moderngl.TRIANGLES)
        ctx.scissor = None
        if self._resolve is not None:
            ctx.copy_framebuffer(self._resolve, self._fbo)
        _gl_flush()
        return _Pending(viewport, None if depth else coverage)

    def _set_inputs(self, program: moderngl.Program, members: set[str], case: Case, matrices: dict[str, bytes]) -> None:
        """The matrix uniforms, the case's uniforms and every texture, before a draw."""
        for name, data in matrices.items():
            if name in members:
                _uniform(program, name).write(data)
        # Uniform values persist in a program across draws: a case that does not set one gets the
        # value the program linked with (its initializer), not the previous case's.
        initial = self._initial_uniforms.setdefault(program.glo, {
            name: _uniform(program, name).value for name in self._case_uniform_names if name in members})
        for name, value in initial.items():
            wanted = case.uniforms.get(name, value)
            if isinstance(wanted, list):
                wanted = tuple(type(v)(w) for v, w in zip(value, wanted)) if isinstance(value, tuple) else tuple(wanted)
            elif isinstance(value, (int, bool)):  # spec values arrive as floats; int/bool uniforms want ints
                wanted = type(value)(round(wanted))
            _uniform(program, name).value = wanted
        self._bind_textures(program, members, case)

    def draw_square(self, program: moderngl.Program, case: Case, matrices: dict[str, np.ndarray], side: int,
                    depth: bool) -> Frame:
        """One of the measurement's draws (:mod:`grader.engine.measure`): a square of the mesh's
        attributes filling a ``side`` x ``side`` frame (texture coordinates 0..1, normal +z), with
        ``matrices`` (semantic -> 4x4) for the matrix uniforms and the case's uniforms and textures
        bound as for every draw, in the state of the graded draws (``depth``: with the depth
        buffer and test, as those were), so the driver reuses the program's compiled variant."""
        members = set(program)
        self._set_inputs(program, members, case, {name: scene.gl_bytes(matrices[sem]) for name, sem in
                                                  self.spec.uniforms.items() if sem in matrices})
        vao = self._square_array(program, members)
        ctx = self.ctx
        (self._fbo if depth else self._colour_framebuffer()).use()
        ctx.viewport = ctx.scissor = (0, 0, side, side)
        self._clear_and_set_state(depth, atlas=False)
        vao.render(moderngl.TRIANGLES)
        ctx.scissor = None
        fb = self._fbo if depth else self._colour_framebuffer()
        raw = np.frombuffer(fb.read((0, 0, side, side), components=4, dtype="f4"), dtype=np.float32)
        return Frame(raw.reshape(side, side, 4), np.ones((side, side), bool))

    def _square_array(self, program: moderngl.Program, members: set[str]) -> moderngl.VertexArray:
        """The measurement's square for ``program``: one vertex array per program, beside its mesh's."""
        vao = self._square_vaos.get(program.glo)
        if vao is None:
            if not self._square:
                data = {"position": [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], "normal": [[0, 0, 1]] * 4,
                        "texcoord": [[0, 0], [1, 0], [1, 1], [0, 1]]}
                self._square = {sem: self.ctx.buffer(np.array(v, np.float32).tobytes()) for sem, v in data.items()}
                self._square["index"] = self.ctx.buffer(np.array([0, 1, 2, 0, 2, 3], np.uint32).tobytes())
            content = [(self._square[sem], "3f" if sem != "texcoord" else "2f", name)
                       for name, sem in self.spec.mesh.attributes.items() if name in members]
            vao = self._square_vaos[program.glo] = self.ctx.vertex_array(program, content, self._square["index"],
                                                                         index_element_size=4)
        return vao

    def _bind_textures(self, program: moderngl.Program, members: set[str], case: Case) -> None:
        """Every texture the spec names on its unit, and nothing on any other unit this context
        has bound, before every draw, as the course program does whatever the shader.

        A sampler the course program never sets reads unit 0 (a ``layout(binding)`` reads its
        own unit), so binding only the samplers a program uses left those units holding what an
        earlier render, of the references or of another submission or assignment, put there: the
        slide's ``dmap`` for ``color`` graded 100 right after the references were drawn and 19.8
        on a warm cache. Now what any unit holds is a function of the spec and the case alone."""
        for tex in self.spec.textures:
            if tex.sampler in members:
                _uniform(program, tex.sampler).value = tex.unit
            self._texture(tex.sampler, case).use(location=tex.unit)
        for unit in sorted(_touched_units(self.ctx)):  # every renderer's units on this context, and moderngl's own
            for cube in (False, True):
                if (unit, cube) not in self._wanted_units:
                    _unbind_texture(unit, cube)

    def _clear_and_set_state(self, depth: bool, atlas: bool) -> None:
        """Clear the bound target (and its depth, when the draw uses it) and set the spec's render
        state for one draw: depth test, culling, blending, winding."""
        ctx, rs = self.ctx, self.spec.render
        if depth:
            ctx.clear(*rs.clear_color, depth=1.0)
        else:
            ctx.clear(*rs.clear_color)
        flags = moderngl.DEPTH_TEST if rs.depth_test and depth else 0
        # An atlas draw shades both hemispheres (no culling) and tests no depth: its triangles
        # do not overlap in texture space. The test stays enabled, passing always, only so that
        # depth is written and read back as coverage.
        ctx.depth_func = "1" if atlas else "<"
        if atlas:
            flags = moderngl.DEPTH_TEST if depth else 0
        elif rs.cull_face != "none":
            flags |= moderngl.CULL_FACE
            ctx.cull_face = rs.cull_face
        if rs.blend == "alpha":
            flags |= moderngl.BLEND
            ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        ctx.front_face = "ccw"
        ctx.enable_only(flags)

    def _case_matrices(self, case: Case, jitter_rad: float) -> dict[str, bytes]:
        """The case's matrix uniforms as GL bytes, computed once per pose."""
        key = (case.t, jitter_rad, case.angle_offset_deg, case.tilt_deg)
        if key not in self._matrices:
            mats = scene.matrices(self.spec, case.t, self.size, jitter_rad + np.radians(case.angle_offset_deg),
                                  np.radians(case.tilt_deg))
            self._matrices[key] = {name: scene.gl_bytes(mats[sem]) for name, sem in self.spec.uniforms.items()}
        return self._matrices[key]

    def _vertex_array(self, program: moderngl.Program, members: set[str]) -> moderngl.VertexArray:
        """One vertex array per program, holding only the attributes it uses."""
        vao = self._vaos.get(program.glo)
        if vao is None:
            content = [(self._buffer(sem), "3f" if sem != "texcoord" else "2f", name)
                       for name, sem in self.spec.mesh.attributes.items() if name in members]
            vao = self._vaos[program.glo] = self.ctx.vertex_array(program, content, self._index, index_element_size=4)
        return vao

    def forget(self, program: moderngl.Program) -> None:
        """Release what the renderer made for a program about to be released."""
        self._initial_uniforms.pop(program.glo, None)
        for vaos in (self._vaos, self._square_vaos):
            vao = vaos.pop(program.glo, None)
            if vao is not None:
                vao.release()

    def collect(self, pending: _Pending) -> Frame:
        x, y, w, h = pending.viewport
        if pending.coverage is not None:
            raw = self._colour_framebuffer().read(pending.viewport, components=4, dtype="f4")
            return Frame(np.frombuffer(raw, dtype=np.float32).reshape(h, w, 4), pending.coverage)
        source = self._resolve if self._resolve is not None else self._fbo
        # RGBA as stored: a straight copy (reading 3 of 4 channels costs a conversion)
        rgba = np.frombuffer(source.read(pending.viewport, components=4, dtype="f4"), dtype=np.float32).reshape(h, w, 4)
        depth = np.frombuffer(source.read(pending.viewport, attachment=-1, components=1, dtype="f4"), dtype=np.float32).reshape(h, w)
        return Frame(rgba, np.ascontiguousarray(depth[::-1] < 1.0))

    def release(self) -> None:
        for obj in (*self._vaos.values(), *self._square_vaos.values(), *self._buffers.values(), *self._square.values(),
                    *self._textures.values(), self._index):
            obj.release()
        self._vaos.clear()
        self._square_vaos.clear()
        self._square.clear()
        if self._color_only is not None:
            self._color_only.release()
        self._fbo.release()
        if self._resolve is not None:
            self._resolve.release()
        for attachment in self._attachments:
            attachment.release()
        self._buffers.clear()
        self._textures.clear()


@dataclass(frozen=True, eq=False)
class _Pending:
    viewport: tuple[int, int, int, int]
    coverage: np.ndarray | None  # known coverage of a depth-free draw


def _gl_function(name: bytes, *argtypes):
    """A GL entry point moderngl does not bind, from ``eglGetProcAddress``; None without one."""
    try:
        egl = ctypes.CDLL("libEGL.so.1")
    except OSError:
        return None
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    addr = egl.eglGetProcAddress(name)
    return ctypes.CFUNCTYPE(None, *argtypes)(addr) if addr else None


_FLUSH = None


def _gl_flush() -> None:
    """glFlush (moderngl has no binding): hands queued work to the driver's threads now."""
    global _FLUSH
    if _FLUSH is None:
        _FLUSH = _gl_function(b"glFlush") or (lambda: None)  # without it, reads still synchronise
    _FLUSH()


GL_TEXTURE0 = 0x84C0
_ACTIVE_TEXTURE = None
_BIND_TEXTURE = None


def _touched_units(ctx: moderngl.Context) -> set[int]:
    """The texture units any renderer on ``ctx`` has bound a texture to (renderers of several
    assignments share a worker's context), kept on the context itself."""
    if not isinstance(ctx.extra, dict):
        ctx.extra = {}
    return ctx.extra.setdefault("grader_texture_units", set())


def _unbind_texture(unit: int, cube: bool) -> None:
    """Texture object 0 (incomplete: it samples as black) on ``unit``'s 2-D or cube-map target."""
    global _ACTIVE_TEXTURE, _BIND_TEXTURE
    if _BIND_TEXTURE is None:
        _ACTIVE_TEXTURE = _gl_function(b"glActiveTexture", ctypes.c_uint)
        _BIND_TEXTURE = _gl_function(b"glBindTexture", ctypes.c_uint, ctypes.c_uint)
        if _ACTIVE_TEXTURE is None or _BIND_TEXTURE is None:
            raise RuntimeError("unbinding a texture unit needs glActiveTexture and glBindTexture, which this EGL does not provide")
    assert _ACTIVE_TEXTURE is not None
    _ACTIVE_TEXTURE(GL_TEXTURE0 + unit)
    _BIND_TEXTURE(GL_TEXTURE_CUBE_MAP if cube else GL_TEXTURE_2D, 0)


GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_MIRRORED_REPEAT = 0x0DE1, 0x2802, 0x2803, 0x8370
_TEX_PARAMETER_I = None


def _mirror_bound_texture() -> None:
    """``wrap = "mirrored_repeat"`` for the 2-D texture bound to the active unit (moderngl sets
    repeat or clamp only): glTexParameteri on both axes."""
    global _TEX_PARAMETER_I
    if _TEX_PARAMETER_I is None:
        _TEX_PARAMETER_I = _gl_function(b"glTexParameteri", ctypes.c_uint, ctypes.c_uint, ctypes.c_int)
        if _TEX_PARAMETER_I is None:
            raise RuntimeError('wrap = "mirrored_repeat" needs glTexParameteri, which this EGL does not provide')
    for axis in (GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T):
        _TEX_PARAMETER_I(GL_TEXTURE_2D, axis, GL_MIRRORED_REPEAT)


GL_TEXTURE_CUBE_MAP, GL_TEXTURE_WRAP_R, GL_REPEAT, GL_CLAMP_TO_EDGE = 0x8513, 0x8072, 0x2901, 0x812F
_WRAP_MODES = {"repeat": GL_REPEAT, "clamp_to_edge": GL_CLAMP_TO_EDGE, "mirrored_repeat": GL_MIRRORED_REPEAT}


def _wrap_bound_cube(wrap: str) -> None:
    """The declared wrap on all three axes of the cube map bound to the active unit."""
    global _TEX_PARAMETER_I
    if _TEX_PARAMETER_I is None:
        _TEX_PARAMETER_I = _gl_function(b"glTexParameteri", ctypes.c_uint, ctypes.c_uint, ctypes.c_int)
        if _TEX_PARAMETER_I is None:
            raise RuntimeError("a cube map's wrap needs glTexParameteri, which this EGL does not provide")
    for axis in (GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R):
        _TEX_PARAMETER_I(GL_TEXTURE_CUBE_MAP, axis, _WRAP_MODES[wrap])
