"""The scene as numbers: mesh arrays, camera and per-case matrices. numpy only, no GL.

Matrices are returned row-major (numpy convention); :func:`gl_bytes` gives the column-major
float32 bytes GLSL expects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grader.engine.assignment import Camera, Mesh, Spec


@dataclass(frozen=True)
class MeshArrays:
    position: np.ndarray  # (V, 3) float32
    normal: np.ndarray  # (V, 3) float32
    texcoord: np.ndarray  # (V, 2) float32
    indices: np.ndarray  # (F*3,) uint32

    def attribute(self, semantic: str) -> np.ndarray:
        return getattr(self, semantic)


def sphere(mesh: Mesh) -> MeshArrays:
    """The course's sphere: (slices+1)x(stacks+1) vertices, two CCW triangles per quad.

    Computed in float32 with the course's spelling of pi, like the C++ original.
    """
    f32 = np.float32
    slices, stacks = mesh.slices, mesh.stacks
    j = np.arange(stacks + 1, dtype=f32)
    i = np.arange(slices + 1, dtype=f32)
    t = j / f32(stacks)
    s = i / f32(slices)
    ph = f32(mesh.pi) * t
    th = f32(-2.0) * f32(mesh.pi) * s
    y = np.cos(ph)[:, None] * np.ones_like(s)[None, :]
    r = np.sin(ph)[:, None]
    x = r * np.cos(th)[None, :]
    z = r * np.sin(th)[None, :]
    normal = np.stack([x, y, z], axis=-1).reshape(-1, 3).astype(f32)
    position = (normal * f32(mesh.radius)).astype(f32)
    tc = np.stack(np.broadcast_arrays(s[None, :], t[:, None]), axis=-1).reshape(-1, 2).astype(f32)
    jj, ii = np.meshgrid(np.arange(stacks), np.arange(slices), indexing="ij")
    c = ((slices + 1) * jj + ii).reshape(-1)
    upper = np.stack([c, c + slices + 2, c + 1], axis=-1)
    lower = np.stack([c, c + slices + 1, c + slices + 2], axis=-1)
    faces = np.stack([upper, lower], axis=1).reshape(-1)
    return MeshArrays(position, normal, tc, faces.astype(np.uint32))


def build_mesh(mesh: Mesh) -> MeshArrays:
    if mesh.kind == "sphere":
        return sphere(mesh)
    raise ValueError(f"unknown mesh kind {mesh.kind!r}")


CONVEX_KINDS = frozenset({"sphere"})


def occlusion_free(spec: Spec) -> bool:
    """True when no two fragments of a draw can land on one pixel, so a depth test could never
    reject one: a convex closed mesh drawn with back faces culled (the vertex shaders move it
    rigidly). Such a draw needs no depth buffer once its coverage is known."""
    return spec.mesh.kind in CONVEX_KINDS and spec.render.cull_face == "back"


def look_at(eye, center, up) -> np.ndarray:
    eye, center, up = (np.asarray(v, dtype=np.float64) for v in (eye, center, up))
    z = eye - center
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.identity(4)
    m[0, :3], m[1, :3], m[2, :3] = x, y, z
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fovy: float, aspect: float, near: float, far: float) -> np.ndarray:
    """gluPerspective with ``fovy`` in radians."""
    f = 1.0 / np.tan(fovy * 0.5)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = -(far + near) / (far - near)
    m[2, 3] = -2.0 * far * near / (far - near)
    m[3, 2] = -1.0
    return m


def rotation(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    x, y, z = a
    c, s = np.cos(angle), np.sin(angle)
    m = np.identity(4)
    m[:3, :3] = [
        [x * x * (1 - c) + c, x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
        [y * x * (1 - c) + z * s, y * y * (1 - c) + c, y * z * (1 - c) - x * s],
        [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, z * z * (1 - c) + c],
    ]
    return m


def normal_matrix(mw: np.ndarray) -> np.ndarray:
    """Inverse transpose of the upper 3x3, embedded in a 4x4 with no translation."""
    m = np.identity(4)
    m[:3, :3] = np.linalg.inv(mw[:3, :3]).T
    return m


def matrices(spec: Spec, t: float, size: tuple[int, int] | None = None, jitter_rad: float = 0.0,
             tilt_rad: float = 0.0) -> dict[str, np.ndarray]:
    """Every matrix semantic for animation phase ``t`` (an extra spin angle and an x-axis tilt
    of the model are for stress and stability runs; both are 0 in the course's program)."""
    cam: Camera = spec.camera
    width, height = size or spec.render.size
    view = look_at(cam.eye, cam.center, cam.up)
    angle = np.float32(spec.animation.radians_per_cycle) * np.float32(t) + jitter_rad
    model = rotation(spec.animation.axis, float(angle))
    if tilt_rad:
        model = rotation((1.0, 0.0, 0.0), tilt_rad) @ model
    mw = view @ model
    proj = perspective(cam.fovy, width / height, cam.near, cam.far)
    return {
        "modelview": mw,
        "normal_matrix": normal_matrix(mw),
        "projection": proj,
        "modelview_projection": proj @ mw,
    }


def gl_bytes(m: np.ndarray) -> bytes:
    """Column-major float32 bytes for a ``mat4`` uniform."""
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()
