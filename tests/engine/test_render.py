"""Render-side details that change no grade: the 8-bit conversion, depth-free draws, demotion."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from grader.engine import intake
from grader.engine.render import Frame
from grader.engine.result import Status
from grader.lab import samples
from grader.sandbox import DEMOTED_NICE, PoolConfig, WorkerPool, proc_stat
from tests.conftest import ENDLESS, shader


def _slow_8bit(rgb: np.ndarray) -> np.ndarray:
    rgb = np.clip(rgb, 0.0, 1.0)
    rgb = np.where(np.isnan(rgb), np.float32(0.0), rgb)
    return np.rint(rgb * np.float32(255.0)).astype(np.uint8)


def _frame(rgb: np.ndarray) -> Frame:
    h, w = rgb.shape[:2]
    raw = np.concatenate([rgb, np.zeros((h, w, 1), np.float32)], axis=-1)[::-1].copy()  # as read back
    return Frame(raw, np.ones((h, w), bool))


def test_fast_8bit_conversion_equals_clamp_and_round_half_even():
    rng = np.random.default_rng(5)
    rgb = (rng.random((64, 96, 3)) * 1.4 - 0.2).astype(np.float32)
    rgb[0, :, 0] = (np.arange(96) % 256 + 0.5) / 255  # exact halves: ties go to even, as np.rint
    f = _frame(rgb)
    assert f.all_finite and f.count_nonfinite() == 0
    assert np.array_equal(f.to_8bit(), _slow_8bit(rgb))
    assert np.array_equal(f.rgb, rgb)


def test_nonfinite_pixels_show_as_the_window_shows_them():
    rgb = np.full((4, 4, 3), 0.5, np.float32)
    rgb[0, 0] = np.nan
    rgb[1, 1] = np.inf
    rgb[2, 2] = -np.inf
    f = _frame(rgb)
    assert not f.all_finite and f.count_nonfinite() == 3
    out = f.to_8bit()
    assert out[0, 0].tolist() == [0, 0, 0] and out[1, 1].tolist() == [255, 255, 255] and out[2, 2].tolist() == [0, 0, 0]
    assert out[3, 3].tolist() == [128, 128, 128]


@pytest.mark.parametrize("text,drops", [
    ("void main(){ fc = vec4(1.0); }", False),
    ("void main(){ if (tc.x > 2.0) discard; fc = vec4(1.0); }", True),
    ("void main(){ gl_FragDepth = 0.5; fc = vec4(1.0); }", True),
    ("void main(){ gl_SampleMask[0] = 0; fc = vec4(1.0); }", True),
    ("#define D(a, b) a ## b\nvoid main(){ fc = vec4(1.0); }", True),
    ("#define K disc\\\nard\nvoid main(){ fc = vec4(1.0); }", True),
])
def test_shaders_that_may_drop_fragments_are_spotted(text, drops):
    src = intake.decode(("#version 410 core\nin vec2 tc;\nout vec4 fc;\n" + text + "\n").encode())
    assert src.may_drop_fragments is drops


@pytest.mark.egl
def test_depth_free_draws_grade_exactly_like_depth_tested_ones(pool):
    """A discard that never fires sends the same shader down the depth-buffer path: same render
    hash, same coverage, same scores as the depth-free draw of the plain shader."""
    for name in ("reference.frag", "calibration/bad/b05_flipped_y.frag"):
        plain = pool.grade(shader(name)).result
        text = (Path(__file__).resolve().parents[2] / "reference_shaders" / "ggsample09" / name).read_text()
        guarded = text.replace("void main(void)\n{", "void main(void)\n{\n  if (tc.x > 2.0) discard;", 1)
        assert guarded != text
        depth = pool.grade(guarded.encode()).result
        assert plain.status == depth.status == Status.graded
        assert plain.render_sha256 == depth.render_sha256
        assert [c.model_dump() for c in plain.cases] == [c.model_dump() for c in depth.cases]


@pytest.mark.egl
def test_never_seen_copies_grade_like_their_originals(pool):
    for name in ("reference.frag", "calibration/bad/b03_no_spec_gating.frag"):
        base = samples.Sample(name, shader(name))
        a, b = pool.grade(base.data).result, pool.grade(samples.never_seen(base, 123456).data).result
        assert (a.status, a.score, a.render_sha256) == (b.status, b.score, b.render_sha256)


def _nice_values(pid: int) -> list[int]:
    return list(_nice_by_thread(pid).values())


def _nice_by_thread(pid: int) -> dict[int, int]:
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        fields = proc_stat(task / "stat")
        if fields is not None:
            out[int(task.name)] = int(fields[16])  # field 19: nice
    return out


@pytest.mark.egl
def test_a_slow_submission_yields_the_cpu_then_gets_its_priority_back():
    loop = ENDLESS
    with WorkerPool(PoolConfig(workers=1, timeout_s=3.0, demote_after_s=0.3)) as pool:
        (worker,) = pool._workers
        seen: list[list[int]] = []
        stop = threading.Event()

        def watch():
            while not stop.is_set():
                try:
                    seen.append(_nice_values(worker.proc.pid))
                except OSError:
                    pass
                time.sleep(0.05)

        t = threading.Thread(target=watch)
        t.start()
        r = pool.grade(loop).result
        stop.set()
        t.join()
        assert r.status == Status.timeout
        # every thread, the rasterizer's too (Mesa's shader-cache thread runs at 19 of its own)
        assert any(vals and all(v >= DEMOTED_NICE for v in vals) and DEMOTED_NICE in vals for vals in seen)
        # a sound shader that merely runs past the demotion point still gets its grade, and the
        # worker that grades the next submission runs at normal priority again (reniced back
        # where that is permitted, else a fresh worker)
        slow = PoolConfig(workers=1, timeout_s=10.0, demote_after_s=0.001)
    with WorkerPool(slow) as pool:
        (first,) = pool._workers
        own = _nice_by_thread(first.proc.pid)
        assert pool.grade(shader("reference.frag")).result.score == 100
        if first.proc.is_alive():  # reniced back (permitted here), each thread to its own value ...
            after = _nice_by_thread(first.proc.pid)
            assert {tid: after[tid] for tid in own} == own
        else:  # ... or retired, and a fresh worker takes the next submission
            assert first not in pool._workers
        assert pool.grade(shader("reference.frag")).result.score == 100


def test_only_a_missing_builtin_is_an_unknown_texture(monkeypatch):
    from grader.engine import assets

    with pytest.raises(assets.AssetError, match="unknown built-in texture 'nope'"):
        assets.builtin("nope")

    def broken():
        return {}["inner"]  # a bug inside a builder

    monkeypatch.setitem(assets._BUILTINS, "broken", broken)
    with pytest.raises(KeyError, match="inner"):
        assets.builtin("broken")


@pytest.mark.egl
def test_mirrored_repeat_mirrors(pool):
    """``wrap = "mirrored_repeat"`` is GL_MIRRORED_REPEAT, not repeat: sampling the colour map at
    -s shows what s shows (nearest filtering, so exactly), and 1 - s does not."""
    import json

    from grader.engine import assignment

    a = assignment.load("ggsample09")
    textures = [t.model_dump(exclude_defaults=True) for t in a.spec.textures]
    textures[0].update(wrap="mirrored_repeat", filter="nearest")
    ref = (a.folder / a.spec.shaders.reference).read_text()
    line = "  fc = texture(color, tc)"
    assert line in ref and textures[0]["sampler"] == "color"
    over = json.dumps({"textures": textures})
    plain, mirrored, shifted = (pool.grade(ref.replace(line, f"  fc = texture(color, {tc})").encode(), overrides=over,
                                           timeout_s=10.0).result for tc in ("tc", "vec2(-tc.x, tc.y)", "vec2(1.0 - tc.x, tc.y)"))
    assert plain.score == 100 and mirrored.render_sha256 == plain.render_sha256
    assert shifted.render_sha256 != plain.render_sha256 and shifted.score < 90


def test_gradient_map_is_the_normal_maps_slope():
    """Blinn's (b_u, b_v) at the normal map's scale: normalize(b_u, b_v, 1) is the normal map's
    normal wherever the gradient is inside [-1, 1]; the alpha channel is the height, as there."""
    from grader.engine import assets

    height = assets.builtin("terrain_height")
    grad = assets.gradient_map(height, 10.0).astype(np.float64) / 255.0
    normal = assets.normal_map(height, 10.0).astype(np.float64) / 255.0
    b = grad[..., :2] * 2.0 - 1.0
    inside = (np.abs(b) < 0.99).all(axis=-1)
    n = np.concatenate([b, np.ones_like(b[..., :1])], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    assert inside.mean() > 0.95
    assert np.abs(n - (normal[..., :3] * 2.0 - 1.0))[inside].max() < 0.02
    assert (grad[..., 2] == 0).all() and np.array_equal(grad[..., 3], normal[..., 3])


@pytest.mark.egl
def test_normalization_cube_map_returns_the_direction_it_is_sampled_with():
    """Every face in GL's order and orientation: texture(cube, d) * 2 - 1 is normalize(d) for
    directions all over the sphere (8-bit steps and bilinear filtering apart)."""
    import moderngl

    from grader.engine import assets, render

    ctx = render.create_context()
    try:
        cube = ctx.texture_cube((16, 16), 3, assets.normalization_cube(16).tobytes())
        cube.filter = (moderngl.LINEAR, moderngl.LINEAR)
        prog = ctx.program(
            vertex_shader="#version 410 core\nin vec2 p; void main(){ gl_Position = vec4(p, 0.0, 1.0); }\n",
            fragment_shader="#version 410 core\nuniform samplerCube c; out vec4 fc;\n"
                            "vec3 dir(){ vec2 a = gl_FragCoord.xy / vec2(64.0, 32.0) * vec2(6.2831853, 3.1415927);\n"
                            "  return vec3(sin(a.y) * cos(a.x), cos(a.y), sin(a.y) * sin(a.x)) * 3.0; }\n"
                            "void main(){ vec3 d = dir(); fc = vec4(abs(texture(c, d).xyz * 2.0 - 1.0 - normalize(d)), 1.0); }\n")
        quad = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], np.float32).tobytes())
        vao = ctx.vertex_array(prog, [(quad, "2f", "p")])
        fbo = ctx.framebuffer([ctx.renderbuffer((64, 32), 4, dtype="f4")])
        fbo.use()
        cube.use(location=0)
        prog["c"].value = 0
        vao.render(moderngl.TRIANGLE_STRIP)
        err = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(32, 64, 4)[..., :3]
        assert err.max() < 0.02, err.max()
    finally:
        ctx.release()


@pytest.mark.egl
def test_a_program_block_releases_the_program_and_what_the_renderer_kept_for_it():
    """``Renderer.program()``: after the block the program is released (a program never drawn
    is gone from GL at once; one drawn, and so still current, is only flagged by GL) and the
    renderer holds nothing under its id, also when the block raises."""
    import ctypes

    import moderngl

    from grader.engine import assets, render
    from grader.engine.assignment import load

    egl = ctypes.CDLL("libEGL.so.1")
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    a = load("ggsample09")
    r = render.Renderer(a, assets.resolve(None))
    is_program = ctypes.CFUNCTYPE(ctypes.c_ubyte, ctypes.c_uint)(egl.eglGetProcAddress(b"glIsProgram"))
    frag = a.read(a.spec.shaders.reference)
    try:
        with r.program(frag, a.vertex_source()) as prog:
            glo = prog.glo
            assert is_program(glo)
        assert not is_program(glo)
        with pytest.raises(KeyError):
            with r.program(frag, a.vertex_source()) as prog:
                glo = prog.glo
                raise KeyError("the block fails")
        assert not is_program(glo)
        with r.program(frag, a.vertex_source()) as prog:
            glo = prog.glo
            r.draw(prog, a.spec.cases[0])
            assert glo in r._vaos and glo in r._initial_uniforms
        assert isinstance(prog.mglo, moderngl.InvalidObject) and glo not in r._vaos and glo not in r._initial_uniforms
    finally:
        r.release()
