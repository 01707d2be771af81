"""``grader refs``: golden renders of every assignment's reference and starter, and drift checks.

``reference_shaders/<a>/goldens/`` holds, for the built-in assets, one PNG per case and role
(``builtin/<case>-<role>.png``) and, for every asset set, numbers in ``manifest.json``: the
frame's SHA-256, per-channel mean and standard deviation, luma percentiles and coverage, plus the
renderer string and library versions they came from. Course textures are never committed, so
for them only the numbers are kept.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import platform
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
from PIL import Image

from grader.engine import metrics as score
from grader.engine.assignment import Assignment

ROLES = ("reference", "starter")
_ARRAY_ROLE = {"reference": "ref", "starter": "starter"}
DEFAULT_TOLERANCE = {
    "max_abs": 2,  # LSB per channel: Mesa builds differ by this much (and the course frames match within it)
    "max_share_over_1": 0.001,  # share of footprint pixels more than 1 LSB off
    "ssim_min": 0.999,  # luma SSIM over the footprint
    "mean_abs": 0.25,  # LSB: per-channel mean drift allowed when only numbers are kept (course assets)
    "std_abs": 0.25,
    "percentile_abs": 1.0,  # LSB, luma p5 / p50 / p95
}


@dataclass
class Check:
    case: str
    role: str
    ok: bool
    max_abs: int | None = None
    share_over_1: float | None = None
    ssim: float | None = None
    flip: float | None = None
    hash_equal: bool = False
    reason: str = ""


_LEVELS = np.arange(256, dtype=np.int64)


def _channel_moments(channel: np.ndarray) -> tuple[float, float]:
    """Mean and (population) standard deviation of one 8-bit channel, from its histogram in
    integers: the sums are exact, so the mean is the one numpy's float64 mean gives (every
    partial sum of 8-bit values is an integer below 2**53) and the variance is the exact one,
    correctly rounded; numpy's two-pass ``std`` of the float64 pixels, which this replaced, agrees
    to about 1e-12 and took two thirds of a reference check's time (a million pixels a frame, read
    with a stride of three)."""
    hist = np.bincount(channel, minlength=256).astype(np.int64)
    n = int(hist.sum())
    s, ss = int(hist @ _LEVELS), int(hist @ (_LEVELS * _LEVELS))
    return s / n, math.sqrt((n * ss - s * s) / (n * n))


def stats(rgb8: np.ndarray, coverage: np.ndarray) -> dict:
    """Numbers that describe a frame without holding its pixels."""
    moments = [_channel_moments(np.ascontiguousarray(rgb8[..., c]).ravel()) for c in range(3)]
    luma = score.luminance(rgb8.astype(np.float32))[coverage] if coverage.any() else np.zeros(1, np.float32)
    return {"sha256": hashlib.sha256(rgb8.tobytes()).hexdigest(),
            "mean": [round(m, 4) for m, _ in moments],
            "std": [round(sd, 4) for _, sd in moments],
            "luma_percentiles": [round(float(v), 3) for v in np.percentile(luma, [5, 50, 95])],
            "coverage_px": int(coverage.sum())}


def versions() -> dict:
    out = {"python": platform.python_version()}
    for pkg in ("moderngl", "glcontext", "numpy", "pillow", "opencv-python-headless"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def manifest_path(a: Assignment) -> Path:
    return a.folder / "goldens" / "manifest.json"


def load_manifest(a: Assignment) -> dict:
    path = manifest_path(a)
    if path.is_file():
        return json.loads(path.read_text(encoding="utf-8"))
    return {"assignment": a.name, "tolerance": dict(DEFAULT_TOLERANCE), "sets": {}}


def _png(rgb8: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(rgb8).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def _frames(arrays: dict, case: str, role: str) -> tuple[np.ndarray, np.ndarray]:
    r = _ARRAY_ROLE[role]
    return arrays[f"{case}/{r}/rgb"], arrays[f"{case}/{r}/cov"]


def update(a: Assignment, arrays: dict, info: dict, asset_kind: str) -> list[str]:
    """Rewrite goldens and manifest for one asset set; return what changed, one line each."""
    manifest = load_manifest(a)
    old = manifest["sets"].get(asset_kind, {}).get("cases", {})
    new_cases: dict = {}
    changes = []
    folder = a.folder / "goldens" / "builtin"
    for case in a.spec.cases:
        new_cases[case.name] = {}
        for role in ROLES:
            rgb8, cov = _frames(arrays, case.name, role)
            st = stats(rgb8, cov)
            new_cases[case.name][role] = st
            before = old.get(case.name, {}).get(role)
            if before is None:
                changes.append(f"{case.name}/{role}: new")
            elif before["sha256"] != st["sha256"]:
                changes.append(f"{case.name}/{role}: changed (mean {before['mean']} -> {st['mean']})")
            if asset_kind == "builtin":
                folder.mkdir(parents=True, exist_ok=True)
                (folder / f"{case.name}-{role}.png").write_bytes(_png(rgb8))
    for name in set(old) - set(new_cases):
        changes.append(f"{name}: removed")
        for role in ROLES:
            (folder / f"{name}-{role}.png").unlink(missing_ok=True)
    manifest["sets"][asset_kind] = {"renderer": info.get("renderer", ""), "versions": versions(), "cases": new_cases}
    manifest.setdefault("tolerance", dict(DEFAULT_TOLERANCE))
    manifest_path(a).parent.mkdir(parents=True, exist_ok=True)
    manifest_path(a).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return changes


def _lsb_difference(a8: np.ndarray, b8: np.ndarray) -> np.ndarray:
    """Per pixel, the largest channel difference of two 8-bit frames in LSB (exact in int16)."""
    return np.abs(a8.astype(np.int16) - b8.astype(np.int16)).max(axis=-1)


def _heat(a8: np.ndarray, b8: np.ndarray) -> np.ndarray:
    d = _lsb_difference(a8, b8)
    v = np.clip(d * 32, 0, 255).astype(np.uint8)  # 8 LSB is full scale
    return np.stack([v, v // 3, 255 - v], axis=-1).astype(np.uint8)


def check(a: Assignment, arrays: dict, info: dict, asset_kind: str, out: Path | None = None,
          flip: bool = True) -> list[Check]:
    """Compare fresh renders with the goldens (built-in: pixels; other sets: numbers). ``flip``:
    also report FLIP for a changed frame (about half a second a frame on a CPU; never part of
    the verdict, which the tolerances decide)."""
    manifest = load_manifest(a)
    tol = {**DEFAULT_TOLERANCE, **manifest.get("tolerance", {})}
    known = manifest["sets"].get(asset_kind)
    # llvmpipe is bit-stable run to run and across thread counts and vector widths (docs/REFERENCES.md):
    # on the renderer the goldens came from, any changed pixel is a real change
    same_renderer = bool(known) and known.get("renderer") == info.get("renderer")
    results = []
    for case in a.spec.cases:
        for role in ROLES:
            rgb8, cov = _frames(arrays, case.name, role)
            st = stats(rgb8, cov)
            golden_stats = (known or {}).get("cases", {}).get(case.name, {}).get(role)
            if golden_stats is None:
                results.append(Check(case.name, role, False, reason=f"no golden for {asset_kind} assets: run `grader refs update`"))
                continue
            c = Check(case.name, role, True, hash_equal=golden_stats["sha256"] == st["sha256"])
            png = a.folder / "goldens" / "builtin" / f"{case.name}-{role}.png"
            if asset_kind == "builtin" and png.is_file():
                golden = np.asarray(Image.open(png).convert("RGB"))
                _compare_pixels(c, rgb8, cov, golden, tol, ppd=score.case_flip_ppd(case) if flip else None)
                if same_renderer and c.ok and not c.hash_equal:
                    c.ok, c.reason = False, f"changed on the goldens' own renderer, which is bit-stable (max {c.max_abs} LSB)"
                if not c.ok and out is not None:
                    out.mkdir(parents=True, exist_ok=True)
                    Image.fromarray(rgb8).save(out / f"{case.name}-{role}-new.png")
                    Image.fromarray(golden).save(out / f"{case.name}-{role}-golden.png")
                    Image.fromarray(_heat(rgb8, golden)).save(out / f"{case.name}-{role}-diff.png")
            elif not c.hash_equal:
                _compare_stats(c, st, golden_stats, tol)
                if same_renderer and c.ok:
                    c.ok, c.reason = False, "frame hash changed on the goldens' own renderer, which is bit-stable"
                if not c.ok and out is not None:  # a local file for the instructor; never committed
                    out.mkdir(parents=True, exist_ok=True)
                    Image.fromarray(rgb8).save(out / f"{case.name}-{role}-new.png")
            results.append(c)
    return results


def _compare_pixels(c: Check, new: np.ndarray, cov: np.ndarray, golden: np.ndarray, tol: dict,
                    ppd: float | None = score.FLIP_PPD) -> None:
    """``c``'s pixel statistics of ``new`` against its golden; FLIP at ``ppd`` pixels per degree
    (the case's, as grading uses: half FLIP's default for a half-size case; None: no FLIP)."""
    if golden.shape != new.shape:
        c.ok, c.reason = False, f"size changed: golden {golden.shape[1]}x{golden.shape[0]}, now {new.shape[1]}x{new.shape[0]}"
        return
    diff = _lsb_difference(new, golden)
    foot = cov | (diff > 0)
    c.max_abs = int(diff.max())
    c.share_over_1 = float((diff[foot] > 1).mean()) if foot.any() else 0.0
    box = score.bbox(foot, 6, foot.shape) or (slice(0, new.shape[0]), slice(0, new.shape[1]))
    c.ssim = float(score.ssim_map(score.luma8(new[box]), score.luma8(golden[box]))[foot[box]].mean()) if foot.any() else 1.0
    if ppd is not None:
        c.flip = 0.0 if c.max_abs == 0 else float(score.flip_map(golden[box], new[box], ppd)[foot[box]].mean())
    problems = []
    if c.max_abs > tol["max_abs"]:
        problems.append(f"max difference {c.max_abs} LSB > {tol['max_abs']}")
    if c.share_over_1 > tol["max_share_over_1"]:
        problems.append(f"{c.share_over_1:.2%} of the object's pixels differ by more than 1 LSB")
    if c.ssim < tol["ssim_min"]:
        problems.append(f"SSIM {c.ssim:.5f} < {tol['ssim_min']}")
    if problems:
        c.ok, c.reason = False, "; ".join(problems)


def _compare_stats(c: Check, st: dict, golden: dict, tol: dict) -> None:
    problems = []
    dm = max(abs(x - y) for x, y in zip(st["mean"], golden["mean"]))
    ds = max(abs(x - y) for x, y in zip(st["std"], golden["std"]))
    dp = max(abs(x - y) for x, y in zip(st["luma_percentiles"], golden["luma_percentiles"]))  # LSB
    if dm > tol["mean_abs"]:
        problems.append(f"channel mean moved {dm:.3f} LSB > {tol['mean_abs']}")
    if ds > tol["std_abs"]:
        problems.append(f"channel spread moved {ds:.3f} LSB > {tol['std_abs']}")
    if dp > tol["percentile_abs"]:
        problems.append(f"luma percentiles moved {dp:.2f} LSB > {tol['percentile_abs']}")
    if st["coverage_px"] != golden["coverage_px"]:
        problems.append(f"coverage {st['coverage_px']} px, golden {golden['coverage_px']} px")
    c.reason = "; ".join(problems) or "hash differs, numbers within tolerance"
    c.ok = not problems
