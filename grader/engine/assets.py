"""Texture images: find the course's assets or build deterministic procedural stand-ins.

Course images are read with Pillow from an assets folder named by ``--assets DIR`` or the
environment variable ``GRADER_ASSETS``; they are never copied into the project. Without a
folder the built-in procedural textures are used, so the grader runs anywhere. Pure numpy: no GL.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image

from grader.engine import config
from grader.engine.assignment import Assignment, Texture, TextureOverride

BUILTIN_SIZE = (1024, 512)  # width, height: the course textures' size


class AssetError(RuntimeError):
    """An assets folder was configured but cannot serve a texture."""


@dataclass(frozen=True)
class AssetSet:
    """Where textures come from: ``kind`` is ``"course"`` (a folder) or ``"builtin"``."""

    kind: str
    folder: Path | None = None


def resolve(folder: str | os.PathLike | None = None) -> AssetSet:
    """Pick the asset set: an explicit folder, else ``$GRADER_ASSETS``, else built-in."""
    chosen = folder if folder not in (None, "") else config.assets_folder()
    if chosen is None:
        return AssetSet("builtin")
    path = Path(chosen).expanduser().resolve()
    if not path.is_dir():
        raise AssetError(f"assets folder {path} does not exist")
    return AssetSet("course", path)


def load_image(asset_set: AssetSet, tex: Texture) -> np.ndarray:
    """The texture's source image as uint8 (rows in file order, as the course uploads them).

    Colour textures come back as HxWx4 RGBA, height textures as HxW gray.
    """
    if asset_set.folder is not None and tex.file:
        path = asset_set.folder / tex.file
        if not path.is_file():
            raise AssetError(f"assets folder {asset_set.folder} has no {tex.file}")
        return _decode(str(path), tex.kind)
    assert tex.builtin is not None  # the spec requires a built-in stand-in for every texture
    return builtin(tex.builtin)


@lru_cache(maxsize=8)
def _decode(path: str, kind: str) -> np.ndarray:
    with Image.open(path) as im:
        # Pillow applies the TGA origin bit; the course files are top-left, so Pillow's row order
        # is the file's row order, which is what the course's loader uploads.
        if kind == "color":
            return np.ascontiguousarray(np.asarray(im.convert("RGBA"), dtype=np.uint8))
        bands = im.getbands()
        gray = im.getchannel(0) if bands[0] in ("L", "R") else im.convert("L")
        return np.ascontiguousarray(np.asarray(gray, dtype=np.uint8))


def normal_map(height: np.ndarray, nz: float) -> np.ndarray:
    """RGBA8 normal map from an 8-bit height map, as the course's loader builds it.

    n = normalize(h[x-1] - h[x+1], h[y-1] - h[y+1], nz) with wrap-around neighbours, stored as
    n * 0.5 + 0.5 in RGB and h / 255 in alpha, each quantised to 8 bits (round to nearest).
    """
    h = height.astype(np.float32)
    nx = np.roll(h, 1, axis=1) - np.roll(h, -1, axis=1)
    ny = np.roll(h, 1, axis=0) - np.roll(h, -1, axis=0)
    nzs = np.full_like(h, np.float32(nz))
    n = np.stack([nx, ny, nzs], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    rgba = np.concatenate([n * 0.5 + 0.5, (h / 255.0)[..., None]], axis=-1)
    return np.rint(np.clip(rgba, 0.0, 1.0) * 255.0).astype(np.uint8)


def gradient_map(height: np.ndarray, nz: float) -> np.ndarray:
    """RGBA8 gradient map (Blinn's (b_u, b_v)) from an 8-bit height map, on the normal map's scale.

    b = (h[x-1] - h[x+1], h[y-1] - h[y+1]) / nz with wrap-around neighbours, so that
    normalize(b_u, b_v, 1) is the normal map's normal; clamped to [-1, 1] and stored as
    b * 0.5 + 0.5 in RG, 0 in B (a two-component map) and h / 255 in alpha, each quantised to
    8 bits (round to nearest).
    """
    h = height.astype(np.float32)
    bu = (np.roll(h, 1, axis=1) - np.roll(h, -1, axis=1)) / np.float32(nz)
    bv = (np.roll(h, 1, axis=0) - np.roll(h, -1, axis=0)) / np.float32(nz)
    b = np.clip(np.stack([bu, bv], axis=-1), -1.0, 1.0)
    rgba = np.concatenate([b * 0.5 + 0.5, np.zeros_like(h)[..., None], (h / 255.0)[..., None]], axis=-1)
    return np.rint(np.clip(rgba, 0.0, 1.0) * 255.0).astype(np.uint8)


# GL cube-map face selection (OpenGL 4.5 core, Table 8.19): per face, the direction whose
# (sc, tc, ma) give face coordinates (a, b) = (2s - 1, 2t - 1): sc = a*|ma|, tc = b*|ma|.
_CUBE_FACES = (  # +X, -X, +Y, -Y, +Z, -Z: moderngl's (and GL's) face order
    lambda a, b: (np.ones_like(a), -b, -a),
    lambda a, b: (-np.ones_like(a), -b, a),
    lambda a, b: (a, np.ones_like(a), b),
    lambda a, b: (a, -np.ones_like(a), -b),
    lambda a, b: (a, -b, np.ones_like(a)),
    lambda a, b: (-a, -b, -np.ones_like(a)),
)


@lru_cache(maxsize=4)
def normalization_cube(face_size: int) -> np.ndarray:
    """The normalization cube map: (6, n, n, 3) uint8, faces +X..-Z, rows t = 0 first (GL's
    upload order); each texel holds normalize(its direction) * 0.5 + 0.5, rounded to 8 bits."""
    c = (np.arange(face_size, dtype=np.float64) + 0.5) / face_size * 2.0 - 1.0
    b, a = np.meshgrid(c, c, indexing="ij")  # b: t (rows), a: s (columns)
    faces = []
    for face in _CUBE_FACES:
        d = np.stack(face(a, b), axis=-1)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        faces.append(d * 0.5 + 0.5)
    return np.rint(np.clip(np.stack(faces), 0.0, 1.0) * 255.0).astype(np.uint8)


def texture_pixels(asset_set: AssetSet, tex: Texture, override: TextureOverride | None = None) -> np.ndarray:
    """The RGBA8 pixels the grader uploads for ``tex``, with a case's override applied
    (``nz``: a normal map's strength; ``alpha``: a constant alpha channel); read-only.

    Kept per process, by the texture's and the override's spec: a worker asks for the same
    pixels when it builds a grader (the measurement's masks, an atlas's size) and again when its
    first draws upload them, and a normal map built from the height map was a fifth of a
    worker's start-up, computed four times. The pixels are a function of the asset set and
    those two specs alone (the image files are read once per process too: :func:`_decode`)."""
    return _texture_pixels(asset_set, tex.model_dump_json(), override.model_dump_json() if override else None)


@lru_cache(maxsize=16)
def _texture_pixels(asset_set: AssetSet, tex_json: str, override_json: str | None) -> np.ndarray:
    pixels = _build_pixels(asset_set, Texture.model_validate_json(tex_json),
                           TextureOverride.model_validate_json(override_json) if override_json else None)
    pixels = pixels.view()  # a colour map is the decoded image itself: its own cache keeps its flags
    pixels.setflags(write=False)  # shared by every caller in this process
    return pixels


def _build_pixels(asset_set: AssetSet, tex: Texture, override: TextureOverride | None) -> np.ndarray:
    if override and override.probe:
        probed = probe_pixels(tex.kind, override.probe)
        if probed is not None:
            return probed
    image = builtin(override.builtin) if override and override.builtin else load_image(asset_set, tex)
    nz = override.nz if override and override.nz is not None else tex.nz
    if tex.kind == "normal_from_height":
        pixels = normal_map(image, nz)
    elif tex.kind == "gradient_from_height":
        pixels = gradient_map(image, nz)
    elif tex.kind == "height":
        pixels = np.repeat(image[..., None], 4, axis=-1)
    else:
        pixels = image
    if override and override.noise_lsb:  # +-n LSB on the uploaded RGB texels; alpha (the gate) stays exact
        noise = np.random.RandomState(override.seed).randint(-override.noise_lsb, override.noise_lsb + 1, pixels.shape)
        noise[..., 3] = 0
        pixels = np.clip(pixels.astype(int) + noise, 0, 255).astype(np.uint8)
    if override and override.alpha is not None:
        pixels = pixels.copy()
        pixels[..., 3] = np.uint8(round(override.alpha * 255))
    if tex.rows == "flipped":
        pixels = np.ascontiguousarray(pixels[::-1])
    return pixels


PROBE_TEXELS = 8  # the measurement's images are PROBE_TEXELS x PROBE_TEXELS texels (docs/FEEDBACK.md)
PROBE_SLOPE = 0.8  # the decode image's slopes (gradients) lie in [-PROBE_SLOPE, PROBE_SLOPE]


def probe_gradients() -> np.ndarray:
    """The decode image's slopes per texel, (N, N, 2) as (x, y) over z, from a fixed seed: every
    texel a different tilt, so that a swapped or negated channel, or a mirrored lookup, shows."""
    rng = np.random.RandomState(35)
    return rng.uniform(-PROBE_SLOPE, PROBE_SLOPE, (PROBE_TEXELS, PROBE_TEXELS, 2))


def probe_pixels(kind: str, probe: str) -> np.ndarray | None:
    """The RGBA8 texels of the measurement's image ``probe`` for a texture of ``kind`` (row j
    at t = (j + 0.5) / N, column i at s = (i + 0.5) / N), None where it has none:

    * ``decode``: a normal map's normals normalize(g, 1) as n * 0.5 + 0.5 (a gradient map's g * 0.5
      + 0.5 in RG) from :func:`probe_gradients`, alpha 1 (land); a colour map whose R and G say
      which texel was read ((i + 0.5) / N, (j + 0.5) / N) under B = 1;
    * ``gloss``: ``decode`` with the normal (or gradient) map's alpha 0 (sea: the highlight open);
    * ``region``: a flat normal (slope 0) with alpha 0 (sea) in the left half, 1 on the right; a
      white colour map with alpha 0 in the lower half, 1 above; a height map 0 left, 1 right."""
    n = PROBE_TEXELS
    out = np.full((n, n, 4), 255, np.uint8)
    left = np.arange(n)[None, :] < n // 2
    lower = np.arange(n)[:, None] < n // 2
    if kind in ("normal_from_height", "gradient_from_height"):
        g = np.zeros((n, n, 2)) if probe == "region" else probe_gradients()
        if kind == "normal_from_height":
            v = np.concatenate([g, np.ones((n, n, 1))], axis=-1)
            enc = v / np.linalg.norm(v, axis=-1, keepdims=True) * 0.5 + 0.5
        else:
            enc = np.concatenate([g * 0.5 + 0.5, np.zeros((n, n, 1))], axis=-1)
        out[..., :3] = np.rint(np.clip(enc, 0.0, 1.0) * 255.0)
        if probe == "region":
            out[..., 3] = np.where(left, 0, 255)
        elif probe == "gloss":
            out[..., 3] = 0
    elif kind == "color":
        if probe in ("decode", "gloss"):
            idx = (np.arange(n) + 0.5) / n
            out[..., 0] = np.rint(np.broadcast_to(idx[None, :], (n, n)) * 255.0)
            out[..., 1] = np.rint(np.broadcast_to(idx[:, None], (n, n)) * 255.0)
        else:
            out[..., 3] = np.where(lower, 0, 255)
    elif kind == "height":
        out[...] = np.where(left, 0, 255)[..., None] if probe == "region" else (0 if probe == "gloss" else 255)
    else:
        return None
    return out


def fingerprint(asset_set: AssetSet, assignment: Assignment) -> str:
    """Hash of the texture bytes an assignment uses from this asset set."""
    digest = hashlib.sha256(asset_set.kind.encode())
    for tex in assignment.spec.textures:
        if not tex.is_cube:  # built from face_size alone: no asset bytes
            digest.update(load_image(asset_set, tex).tobytes())
    return digest.hexdigest()


def texture_set(asset_set: AssetSet, assignment: Assignment) -> str:
    """The texture set a result records (``Result.textures``): the first 16 hex digits of
    :func:`fingerprint`. Two runs with the same files get the same id wherever the folder lies,
    so a class graded partly with other files (or the built-in textures) can be found."""
    return fingerprint(asset_set, assignment)[:16]


# --- built-in procedural textures -------------------------------------------------------------


def _value_noise(width: int, height: int, cells: int, seed: int) -> np.ndarray:
    """Smooth periodic-in-x value noise in [0, 1] (legacy RandomState: a frozen bit stream)."""
    rng = np.random.RandomState(seed)
    gw, gh = cells * 2, cells
    grid = rng.random_sample((gh + 1, gw))
    x = np.arange(width) * gw / width
    y = np.arange(height) * gh / height
    x0 = np.floor(x).astype(int)
    y0 = np.floor(y).astype(int)
    fx = x - x0
    fy = y - y0
    sx = fx * fx * (3 - 2 * fx)
    sy = fy * fy * (3 - 2 * fy)
    x1 = (x0 + 1) % gw
    y1 = np.minimum(y0 + 1, gh)
    # Separable: each grid row interpolated along x once (a few rows by the image's width), then
    # those rows blended along y. Every texel gets the same float64 operations on the same values
    # as interpolating the gathered corners per texel, so the image is bit for bit the same.
    along_x = grid[:, x0] * (1 - sx) + grid[:, x1] * sx
    return along_x[y0] * (1 - sy)[:, None] + along_x[y1] * sy[:, None]


def _fbm(width: int, height: int, base_cells: int, octaves: int, seed: int) -> np.ndarray:
    total = np.zeros((height, width))
    amp, norm = 1.0, 0.0
    for o in range(octaves):
        total += amp * _value_noise(width, height, base_cells << o, seed + 97 * o)
        norm += amp
        amp *= 0.5
    return total / norm


@lru_cache(maxsize=1)
def _terrain() -> tuple[np.ndarray, np.ndarray]:
    width, height = BUILTIN_SIZE
    continents = _fbm(width, height, 3, 3, seed=9)
    detail = _fbm(width, height, 16, 4, seed=21)
    land = continents > 0.40
    # heights: rolling relief with fine bumps on land, exactly 0 on the flat sea
    relief = np.clip((continents - 0.40) * 4.0, 0, 1) * 0.45 + detail * 0.55
    h = np.where(land, np.clip(np.rint(relief * 255.0), 1, 255), 0).astype(np.uint8)
    # colour: sandy-brown land shaded by relief, deep blue sea
    shade = 0.55 + 0.45 * detail
    land_rgb = np.stack([200 * shade, 130 * shade, 60 * shade], axis=-1)
    sea_rgb = np.broadcast_to(np.array([20.0, 40.0, 170.0]) * (0.8 + 0.2 * continents[..., None] / 0.40), land_rgb.shape)
    rgb = np.where(land[..., None], land_rgb, sea_rgb)
    rgba = np.concatenate([rgb, np.full((height, width, 1), 255.0)], axis=-1)
    return np.rint(np.clip(rgba, 0, 255)).astype(np.uint8), h


def _steps() -> np.ndarray:
    """Height map of hard steps: 8x4 tiles of 0 and 255 (every edge a cliff)."""
    width, height = BUILTIN_SIZE
    y, x = np.mgrid[0:height, 0:width]
    return np.where(((x // (width // 8)) + (y // (height // 4))) % 2 == 0, 255, 0).astype(np.uint8)


def _noise() -> np.ndarray:
    """Height map of pure white noise in 1..255 (no flat sea)."""
    width, height = BUILTIN_SIZE
    return np.random.RandomState(4).randint(1, 256, (height, width)).astype(np.uint8)


def _specular() -> np.ndarray:
    """Specular (gloss) map for the terrain: bright, even gloss on the sea, dull speckled land."""
    rgba, h = _terrain()
    detail = _fbm(*BUILTIN_SIZE, 24, 3, seed=33)
    land = 0.1 + 0.25 * detail
    gloss = np.where(h == 0, 0.9, land)
    g = np.rint(gloss * 255).astype(np.uint8)
    return np.stack([g, g, g, np.full_like(g, 255)], axis=-1)


def _spots(width: int, height: int, cols: int, rows: int, radius: float) -> np.ndarray:
    """1.0 inside a grid of discs (in texture space), else 0.0."""
    y, x = np.mgrid[0:height, 0:width]
    cx = (x % (width / cols)) / (width / cols) - 0.5
    cy = (y % (height / rows)) / (height / rows) - 0.5
    return ((cx * cx + cy * cy) < radius * radius).astype(np.float64)


def _decal() -> np.ndarray:
    """A decal: red discs with a white ring on a fully transparent background."""
    width, height = BUILTIN_SIZE
    inner = _spots(width, height, 8, 4, 0.28)
    ring = _spots(width, height, 8, 4, 0.36) - inner
    rgb = np.zeros((height, width, 3))
    rgb[inner > 0] = (220, 30, 40)
    rgb[ring > 0] = (250, 250, 250)
    alpha = np.clip(inner + ring, 0, 1) * 255
    return np.rint(np.concatenate([rgb, alpha[..., None]], axis=-1)).astype(np.uint8)


def _cutout() -> np.ndarray:
    """The terrain colour map with round holes: alpha 0 in the holes, 255 elsewhere, and a soft
    ramp between so the 0.5 threshold matters."""
    rgba = _terrain()[0].copy()
    width, height = BUILTIN_SIZE
    y, x = np.mgrid[0:height, 0:width]
    cx = (x % (width / 12)) / (width / 12) - 0.5
    cy = (y % (height / 6)) / (height / 6) - 0.5
    d = np.sqrt(cx * cx + cy * cy)
    rgba[..., 3] = np.rint(np.clip((d - 0.22) / 0.12, 0, 1) * 255).astype(np.uint8)
    return rgba


_BUILTINS = {
    "terrain_color": lambda: _terrain()[0],
    "terrain_height": lambda: _terrain()[1],
    "terrain_specular": _specular,
    "decal_discs": _decal,
    "terrain_with_holes": _cutout,
    "height_steps": _steps,
    "height_noise": _noise,
}


def builtin(name: str) -> np.ndarray:
    """A named built-in procedural texture (deterministic across runs and machines)."""
    make = _BUILTINS.get(name)
    if make is None:  # only a missing name: an error inside a builder is the builder's own
        raise AssetError(f"unknown built-in texture {name!r} (known: {', '.join(sorted(_BUILTINS))})")
    return make()
