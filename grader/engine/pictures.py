"""Pictures of graded cases: PNG and JPEG encoding, bulk reports' thumbnails, and a visible
case's student, reference and difference pictures. Pillow and numpy only, so the encoding
choices live apart from the GL side that renders what they show."""

from __future__ import annotations

import io

import cv2
import numpy as np
from PIL import Image

from grader.engine import metrics as score

JPEG_QUALITY = 92  # the service's previews, with 4:4:4 chroma (no subsampling)
THUMBNAIL_JPEG_QUALITY = 85  # bulk reports' thumbnails
PNG_COMPRESS_LEVEL = 1  # zlib level of PNG pictures: fast, and difference maps are small anyway
DIFF_GAIN = 4.0  # the luma difference picture magnifies differences this many times

# matplotlib's magma colour map (van der Walt and Smith, CC0), 256 entries rounded to 8 bits: the
# map NVIDIA FLIP colours its error maps with, so FLIP and luma difference pictures read alike.
MAGMA = np.frombuffer(bytes.fromhex(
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


def case_pictures(crop8: np.ndarray, prepared: score.Prepared, cache: dict[str, bytes],
                  flip_error: np.ndarray | None, fmt: str = "png") -> dict[str, bytes]:
    """Student, reference and difference pictures of the object's box (outside it the frame
    is the clear colour whatever the shader does), in ``fmt``; the reference's picture is
    encoded once per format into ``cache``. The difference is a palette PNG on the magma map
    (lossless, a few KB): of NVIDIA FLIP's per-pixel error where ``flip_error`` is given (the
    map the metric used), else of the luma difference magnified :data:`DIFF_GAIN` times."""
    if fmt not in cache:
        cache[fmt] = encode(prepared.reference8, fmt)
    if flip_error is not None:  # FLIP's own picture: its magma map at round(255 x error)
        diff = palette_png(np.floor(np.clip(flip_error, 0, 1) * 255 + 0.5).astype(np.uint8), MAGMA)
    else:
        d = score.luma8(crop8) - np.float32(prepared.data_range / 2) - prepared.reference_lum
        diff = palette_png(cv2.convertScaleAbs(d, alpha=DIFF_GAIN * 255.0), MAGMA)
    return {"student": encode(crop8, fmt), "reference": cache[fmt], "diff": diff}


def thumbnails(crop8: np.ndarray, prepared: score.Prepared, cache: dict[str, bytes], width: int) -> dict[str, bytes]:
    """The student's and the reference's thumbnails, ``width`` pixels wide (the reference's
    made once per width into ``cache``)."""
    key = f"thumbnail-{width}"
    if key not in cache:
        cache[key] = thumbnail(prepared.reference8, width)
    return {"student": thumbnail(crop8, width), "reference": cache[key]}
