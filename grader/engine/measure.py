"""Measured findings: what a linked program computes, fitted from draws of the measurement's own
scene (docs/FEEDBACK.md, "Measured findings").

The assignment's ``[probe]`` names a vertex shader that draws the texture square with the light
and half vectors taken from two uniforms, and the samplers that carry the normal (or gradient)
map, the colour map and the highlight's mask. The probe replaces those maps with images the
course never shows (:func:`grader.engine.assets.probe_pixels`): 8 x 8 texels, each drawn as a
3 x 3 block whose middle fragment samples the texel's centre. From the draws:

* **the normal decode**: with the light along +-x, +-y, +-z and the half vector pointing away
  (no highlight), I(+e) - I(-e) = k * n_e for any Lambert term (max(a, 0) - max(-a, 0) = a), so
  the three differences are the decoded normal itself, up to a scale; it is fitted against every
  reading of the map (which channel is x, y, z, their signs, the remap, a strength, a mirrored or
  swapped lookup) and the best fit within :data:`FIT_DEG` is the program's;
* **the ambient**: the darkest of the six draws (one of each pair is unlit);
* **the colour lookup**: the colour map's R and G say which texel was read, over B = 1;
* **the highlight's mask**: flat normals, the light away, the half vector up, minus the same
  draw with the half vector away: the highlight alone, on the four quarters of (mask map alpha
  0 / 1) x (colour alpha 0 / 1), turned into where it shows on the course's own textures.

Pure functions on arrays; :class:`grader.engine.finder.Finder` draws the cases.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import cv2
import numpy as np

from grader.engine import assets
from grader.engine.assignment import Case, Spec, Texture, TextureOverride
from grader.engine.findings import finding
from grader.engine.result import Finding
from grader.i18n import N_

N = assets.PROBE_TEXELS
BLOCK = 3  # fragments per texel edge (odd: the middle one samples the texel's centre)
SIDE = N * BLOCK
FIT_DEG = 2.0  # a decode is the program's when its mean angle to the measured normals is below this
SIGNAL = 0.02  # the least Lambert response (k) worth fitting
LIT = 0.04  # a quarter shows the highlight where it adds at least this much
AXES = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
        "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}
UP, DOWN = [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]
# where a lookup reads texel (j, i) (row, column) from: the texture coordinate as written
LOOKUPS = {"id": "(s, t)", "flip_u": "(1 - s, t)", "flip_v": "(s, 1 - t)", "flip_uv": "(1 - s, 1 - t)", "swap": "(t, s)"}


def _lookup_index(name: str) -> tuple[np.ndarray, np.ndarray]:
    j, i = np.mgrid[0:N, 0:N]
    return {"id": (j, i), "flip_u": (j, N - 1 - i), "flip_v": (N - 1 - j, i), "flip_uv": (N - 1 - j, N - 1 - i),
            "swap": (i, j)}[name]


# --- the cases ---------------------------------------------------------------------------------

DISTANCE = 4.0  # the square's one eye-space point lies this far from the eye
_R = float(np.sqrt(0.5))
# The decode draws: a light along each axis, and a view vector that puts the half vector
# sideways (h = normalize(l + v): no highlight on the texels' normals, whose z is at least 0.66).
DECODE = [("+x", (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)), ("-x", (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
          ("+y", (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)), ("-y", (0.0, -1.0, 0.0), (1.0, 0.0, 0.0)),
          ("+z", (0.0, 0.0, 1.0), (0.29, 0.0, -0.957)), ("-z", (0.0, 0.0, -1.0), (0.0, 0.0, -1.0))]
# The highlight and its dark twin: the same light at 45 degrees, the half vector straight up (on
# the flat normal: the whole highlight), then sideways (none).
HIGHLIGHT = [("highlight", (_R, 0.0, _R), (-_R, 0.0, _R)), ("dark", (_R, 0.0, _R), (0.0, _R, -_R))]
# The highlight's exponent: the same light and half vector on the decode's tilts, on the sea
GLOSS = ("gloss", (_R, 0.0, _R), (-_R, 0.0, _R))


@dataclass(frozen=True)
class Draw:
    case: Case  # the light uniform and the measurement's images
    matrices: dict[str, np.ndarray]  # uniform semantic -> 4x4, for Renderer.draw_square


def probe_draws(spec: Spec) -> list[Draw]:
    """The measurement's draws, in the order :func:`fit` reads them: the six axis lights on the
    decode images, then the highlight and its dark twin on the region images, then the
    highlight on the decode's tilts (the gloss images: the sea). Each puts every
    vertex at the eye-space point -v * DISTANCE (a modelview with no linear part), so the view
    vector is v everywhere, with the normal matrix the identity (the square's tangent frame is
    eye space, for a vertex shader that builds it from the normal as the course's do)."""
    p = spec.probe
    assert p is not None
    maps = [s for s in (p.normal, p.color, p.region) if s]
    out = []
    for name, light, view, image in [(*d, "decode") for d in DECODE] + [(*d, "region") for d in HIGHLIGHT] + \
            [(*GLOSS, "gloss")]:
        point = -np.array(view) * DISTANCE
        modelview = np.eye(4)
        modelview[:3, :3] = 0.0
        modelview[:3, 3] = point
        value = list(light) if p.light_kind == "direction" else [float(v) for v in point + np.array(light)]
        case = Case(name=f"probe:{name}", t=0.0, visible=False, uniforms={p.light: value},
                    textures={s: TextureOverride(probe=image) for s in maps})
        out.append(Draw(case, {"modelview": modelview, "normal_matrix": np.eye(4), "modelview_projection": np.eye(4),
                               "projection": np.eye(4)}))
    return out


def texel_samples(raw: np.ndarray) -> np.ndarray:
    """A measurement frame's (bottom row first, as read back) RGB at each texel's centre: (N, N, 3),
    row j at t = (j + 0.5) / N; non-finite values as 0."""
    c = BLOCK // 2
    return np.nan_to_num(np.asarray(raw[c:SIDE:BLOCK, c:SIDE:BLOCK, :3], dtype=np.float64), nan=0.0, posinf=0.0,
                         neginf=0.0)


# --- the fit -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Decode:
    """How a program turns the map's texels into its normal."""

    lookup: str  # a key of LOOKUPS
    channels: str  # the map channels read as x, y (and z): "rgb", "bgr"; a gradient map's "rg"
    negated: str  # the axes negated after the read: "", "y", "xz"
    remap: bool  # value * 2 - 1 before use
    strength: float  # x and y scaled against z
    error_deg: float


@dataclass
class Measured:
    decode: Decode | None
    response: float  # k: the Lambert term's scale
    ambient: float
    color_lookup: str | None
    highlight: dict[tuple[bool, bool], bool] | None  # (mask map alpha 0, colour alpha 0) -> the highlight shows
    exponent: float | None = None  # the highlight's: spec = k_s (n . h)^e fitted on the tilts
    lights: np.ndarray | None = None  # (6, N, N): the axis draws' blue, for the diffuse law (:func:`diffuse_law`)
    normals: np.ndarray | None = None  # (N, N, 3): the measured normals, unit length
    raw: np.ndarray | None = None  # (draws, N, N, 3): every draw's RGB at the texel centres, for the output curve


def _angles(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Mean angle in degrees of each row of ``predicted`` (hypotheses, texels, 3) to ``measured``."""
    pn = predicted / np.maximum(np.linalg.norm(predicted, axis=-1, keepdims=True), 1e-9)
    mn = measured / np.maximum(np.linalg.norm(measured, axis=-1, keepdims=True), 1e-9)
    return np.degrees(np.arccos(np.clip((pn * mn).sum(-1), -1.0, 1.0))).mean(-1)


def fit_decode(measured: np.ndarray, encoded: np.ndarray, gradient: bool) -> Decode | None:
    """The reading of ``encoded`` (N, N, C texels in [0, 1]) whose normals point where
    ``measured`` (N, N, 3) does, or None when none is within :data:`FIT_DEG`: every reading at
    once (lookup x remap x channel order x signs), first as it is, then with the strength fitted."""
    m = measured.reshape(-1, 3)
    size = np.linalg.norm(m, axis=-1)
    keep = size > 0.3 * np.median(size)
    m = m[keep]
    names = "rgb"[:encoded.shape[-1]]
    signs = np.array(list(itertools.product((1.0, -1.0), repeat=2 if gradient else 3)))
    if gradient:
        signs = np.concatenate([signs, np.ones((len(signs), 1))], axis=1)
    labels, preds = [], []
    for lookup in LOOKUPS:
        j, i = _lookup_index(lookup)
        texels = encoded[j, i].reshape(-1, encoded.shape[-1])[keep]
        for remap in (True, False):
            c = texels * 2.0 - 1.0 if remap else texels
            for perm in itertools.permutations(range(len(names))):
                base = c[:, perm] if not gradient else np.concatenate([c[:, perm], np.ones((len(c), 1))], axis=1)
                preds.append(signs[:, None, :] * base[None])
                labels += [(lookup, "".join(names[q] for q in perm), sg, remap) for sg in signs]
    pred = np.concatenate(preds)
    err = _angles(m[None], pred)
    factor = np.ones(len(pred))
    if err.min() >= FIT_DEG:
        factor = _strength(m, pred)
        err = _angles(m[None], pred * np.stack([factor, factor, np.ones_like(factor)], axis=-1)[:, None, :])
    k = int(np.argmin(err))
    if err[k] >= FIT_DEG:
        return None
    lookup, channels, sg, remap = labels[k]
    negated = "".join(a for a, v in zip("xyz", sg) if v < 0)
    return Decode(lookup, channels, negated, remap, round(float(factor[k]), 2), float(err[k]))


def _strength(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Per hypothesis, the factor on x and y that makes ``predicted``'s tilts (hypotheses,
    texels, 3) the measured ones: the median ratio of their slopes (1 where none is usable)."""
    mz = measured[:, 2]
    tm = np.linalg.norm(measured[:, :2], axis=-1) / np.where(np.abs(mz) > 1e-6, np.abs(mz), np.inf)
    pz = np.abs(predicted[..., 2])
    tp = np.linalg.norm(predicted[..., :2], axis=-1) / np.where(pz > 1e-6, pz, np.inf)
    ok = (tp > 0.15) & (np.abs(mz)[None] > 0.2)
    ratio = np.where(ok, tm[None] / np.where(ok, tp, 1.0), np.nan)
    per = np.full(len(predicted), 1.0)
    rows = ok.any(axis=1)
    if rows.any():
        per[rows] = np.nanmedian(ratio[rows], axis=1)
    return np.clip(np.nan_to_num(per, nan=1.0), 0.25, 4.0)


def fit(samples: list[np.ndarray], encoded: np.ndarray, gradient: bool) -> Measured:
    """What the draws of :func:`probe_cases` (their :func:`texel_samples`, in order) say."""
    blue = [s[..., 2] for s in samples[:6]]  # the decode colour map's B is 1: blue is the lighting alone
    measured = np.stack([blue[0] - blue[1], blue[2] - blue[3], blue[4] - blue[5]], axis=-1)
    response = float(np.median(np.linalg.norm(measured, axis=-1)))
    ambient = float(np.median(np.min(np.stack(blue), axis=0)))
    decode = fit_decode(measured, encoded, gradient) if response > SIGNAL else None
    highlight = None
    if len(samples) >= 8 and decode is not None:  # without a Lambert term to l, the highlight says nothing reliable
        lit = samples[6][..., 2] - samples[7][..., 2]
        half = N // 2
        highlight = {(sea, clear): bool(np.median(lit[rows, cols]) > LIT)
                     for sea, cols in ((True, slice(0, half)), (False, slice(half, N)))
                     for clear, rows in ((True, slice(0, half)), (False, slice(half, N)))}
    exponent = _exponent(samples[8][..., 2], measured, ambient) if len(samples) >= 9 and decode is not None else None
    normals = measured / np.maximum(np.linalg.norm(measured, axis=-1, keepdims=True), 1e-9)
    return Measured(decode, response, ambient, _color_lookup(samples[4]), highlight, exponent, np.stack(blue), normals,
                    np.stack(samples))


def output_curve(student: np.ndarray, reference: np.ndarray) -> tuple[float, float] | None:
    """(gain, gamma) when every draw's value of ``student`` is gain * reference ** gamma (a
    line in log-log within 3 % over the values both have), else None."""
    if student.shape != reference.shape:
        return None
    ok = (reference > 0.03) & (student > 0.003)
    if ok.sum() < 0.5 * (reference > 0.03).sum() or ok.sum() < 50:
        return None
    x, y = np.log(reference[ok]), np.log(student[ok])
    if np.ptp(x) < 0.5:
        return None
    gamma, offset = np.polyfit(x, y, 1)
    if float(np.std(y - (gamma * x + offset))) > 0.03:
        return None
    return float(np.exp(offset)), float(gamma)


WRAPS = np.round(np.arange(0.0, 1.0001, 0.05), 2)  # the wrapped Lambert terms tried: (n . l + w) / (1 + w)


def diffuse_law(lights: np.ndarray, ambient: float, normals: np.ndarray) -> tuple[str, float] | None:
    """Which diffuse law the axis draws ``lights`` (6, N, N) follow on the reference's
    ``normals``: ``("l", w)``, a Lambert term of the light vector wrapped by w (0: plain), or
    ``("h", 0.0)``, a Lambert term of the half vector; each fitted with its own scale by least
    squares over the draws less the ambient. None when no law fits within a tenth of the signal."""
    signal = lights - ambient
    scale = float(np.abs(signal).mean())
    if scale < SIGNAL:
        return None
    halves = [np.array(light) + np.array(view) for _n, light, view in DECODE]
    laws = [(("l", float(w)), [np.maximum((normals @ np.array(light) + w) / (1 + w), 0.0) for _n, light, _v in DECODE])
            for w in WRAPS]
    laws.append((("h", 0.0), [np.maximum(normals @ (h / np.linalg.norm(h)), 0.0) for h in halves]))
    best, best_err = None, np.inf
    for law, terms in laws:
        x = np.stack(terms)
        k = float((x * signal).sum() / max(float((x * x).sum()), 1e-12))
        err = float(np.abs(signal - k * x).mean())
        if err < best_err - 1e-6:
            best, best_err = law, err
    return best if best_err < 0.1 * scale else None


def _exponent(blue: np.ndarray, measured: np.ndarray, ambient: float) -> float | None:
    """The highlight's exponent from the gloss draw: what the draw adds over the ambient and the
    Lambert term (known from the axis lights: max(k n . l, 0) = max(m . l, 0)) is k_s (n . h)^e
    with h = +z, a line in log-log over the texels where it shows; None with too few of them."""
    light = np.array(GLOSS[1])
    spec = blue - ambient - np.maximum(measured @ light, 0.0)
    nz = measured[..., 2] / np.maximum(np.linalg.norm(measured, axis=-1), 1e-9)
    ok = (spec > 0.004) & (nz > 0.3) & (nz < 0.995)
    if ok.sum() < 6 or np.ptp(np.log(nz[ok])) < 0.02:
        return None
    slope = np.polyfit(np.log(nz[ok]), np.log(spec[ok]), 1)[0]
    return float(slope) if slope > 0.5 else None


def _color_lookup(sample: np.ndarray) -> str | None:
    """Which lookup the decode colour map's R/B and G/B show (the texel each centre read), or
    None when the colour map's coordinate does not show (not read, or read otherwise)."""
    b = sample[..., 2]
    ok = b > 0.03
    if ok.mean() < 0.9:
        return None
    u, v = sample[..., 0] / np.where(ok, b, 1.0), sample[..., 1] / np.where(ok, b, 1.0)
    if u[ok].std() < 0.15 or v[ok].std() < 0.15:
        return None
    i2 = np.clip(np.floor(u * N), 0, N - 1).astype(int)
    j2 = np.clip(np.floor(v * N), 0, N - 1).astype(int)
    for name in LOOKUPS:
        j, i = _lookup_index(name)
        if ((j2 == j) & (i2 == i) & ok).mean() >= 0.9:
            return name
    return None


def encoded_map(tex: Texture) -> np.ndarray:
    """The decode image's texels of the normal (or gradient) map in [0, 1], the channels a
    reading may use: RGB of a normal map, RG of a gradient map."""
    px = assets.probe_pixels(tex.kind, "decode")
    assert px is not None
    return px[..., :2 if tex.kind == "gradient_from_height" else 3].astype(np.float64) / 255.0


# --- the highlight on the course's textures -----------------------------------------------------

def region(highlight: dict[tuple[bool, bool], bool], mask_alpha: np.ndarray, color_alpha: np.ndarray | None) -> str | None:
    """Where a highlight with the quarters ``highlight`` shows on the course's textures (the mask
    map's and the colour map's alpha, uint8): ``nowhere``, ``everywhere``, ``ocean`` (where the
    mask map's alpha is 0), ``land`` (where it is not), or None (elsewhere)."""
    sea = mask_alpha == 0
    clear = np.zeros_like(sea) if color_alpha is None else cv2.resize(
        (color_alpha == 0).astype(np.uint8), sea.shape[::-1], interpolation=cv2.INTER_NEAREST).astype(bool)
    shows = np.zeros_like(sea)
    for (s, c), on in highlight.items():
        if on:
            shows |= (sea == s) & (clear == c)
    if not shows.any():
        return "nowhere"
    if shows.all():
        return "everywhere"
    if (shows == sea).mean() > 0.99:
        return "ocean"
    if (shows == ~sea).mean() > 0.99:
        return "land"
    return None


def mask_source(highlight: dict[tuple[bool, bool], bool]) -> str | None:
    """Which map's alpha the highlight's mask follows: ``mask`` (the region map), ``color``, or
    None (both, or neither)."""
    by_sea = all(highlight[(True, c)] == highlight[(True, not c)] for c in (True, False)) and \
        all(highlight[(False, c)] == highlight[(False, not c)] for c in (True, False))
    by_color = all(highlight[(True, c)] == highlight[(False, c)] for c in (True, False))
    if by_sea and not by_color:
        return "mask"
    if by_color and not by_sea:
        return "color"
    return None


# --- what differs from the reference, in the student's words -----------------------------------

CHANNELS = N_("Your shader reads the normal map's %(x)s channel as x, its %(y)s channel as y and its %(z)s channel "
              "as z; the map holds x, y and z in %(ex)s, %(ey)s and %(ez)s.")
CHANNELS_GRADIENT = N_("Your shader reads the gradient map's %(x)s channel as b_u and its %(y)s channel as b_v; the map "
                       "holds b_u in %(ex)s and b_v in %(ey)s.")
SIGN = N_("Your shader turns the normal's %(axes)s around: it negates the %(axes)s of what the map holds, so the relief "
          "is lit from the wrong side.")
NO_REMAP = N_("Your shader uses the map's values as they are, in [0, 1]: remap them to [-1, 1] (value * 2.0 - 1.0) "
              "before they are a direction.")
EXTRA_REMAP = N_("Your shader remaps the map's values with value * 2.0 - 1.0, which this map does not need.")
STRENGTH = N_("Your shader makes the relief %(factor)s times as steep as the map holds it: it scales the normal's x and "
              "y against its z.")
NORMAL_LOOKUP = N_("Your shader reads the normal map at %(expression)s instead of at the texture coordinate (s, t): the "
                   "relief comes out mirrored or turned.")
COLOR_LOOKUP = N_("Your shader reads the colour map at %(expression)s instead of at the texture coordinate (s, t): the "
                  "picture comes out mirrored or turned.")
AMBIENT_MISSING = N_("Your shader has no ambient term: where the light does not reach, the surface is black instead of "
                     "dimly lit.")
AMBIENT_SCALED = N_("Your shader's ambient term is %(ratio)s times the reference's: the unlit side comes out too dark "
                    "or too bright.")
EXPONENT = N_("Your highlight's shininess (the exponent) is about %(exponent)s where it should be %(reference)s: the "
              "highlight comes out too wide or too narrow.")
DIFFUSE_WRAP = N_("Your diffuse term is wrapped: it lights the surface as (n . l + %(wrap)s) / (1 + %(wrap)s) "
                  "instead of n . l, so light reaches past the terminator and the relief looks flatter.")
DIFFUSE_HALF = N_("Your diffuse term follows the half vector h, not the light vector l: the shading moves with the "
                  "viewer instead of with the light.")
OUTPUT_CURVE = N_("Your shader bends its output: every colour it writes is about %(gain)s x (the right colour) ^ "
                  "%(gamma)s, a gain or a gamma curve on the whole result.")
SPECULAR_MISSING = N_("Your shader adds no highlight at all: under every light and half vector the grader tried, on "
                      "sea and on land, the specular term adds nothing.")
_NOWHERE = {
    "color": N_("The highlight is masked out everywhere: the mask reads the colour map's alpha, which is %(value)s on "
                "the whole map."),
    "normal_from_height": N_("The highlight is masked out everywhere: the mask reads the normal map's alpha, which is "
                             "%(value)s on the whole map."),
    "gradient_from_height": N_("The highlight is masked out everywhere: the mask reads the gradient map's alpha, which "
                               "is %(value)s on the whole map."),
    "height": N_("The highlight is masked out everywhere: the mask reads the height map, which is %(value)s on the "
                 "whole map."),
}
REGION_NOWHERE_BOTH = N_("The highlight is masked out everywhere: on the course's textures its mask is never open.")
REGION_EVERYWHERE = N_("The highlight is not masked: it shows everywhere, on the land as well as on the sea (where the "
                       "height, the alpha of `%(name)s`, is 0).")
REGION_LAND = N_("The highlight is masked the wrong way round: it shows on the land and not on the sea (where the "
                 "height, the alpha of `%(name)s`, is 0).")
REGION_OCEAN = N_("The highlight shows only on the sea (where the alpha of `%(name)s` is 0), not everywhere.")
_CHANNEL = {"r": "R", "g": "G", "b": "B"}
_REGION_TEXT = {"everywhere": REGION_EVERYWHERE, "land": REGION_LAND, "ocean": REGION_OCEAN}


@dataclass(frozen=True)
class Textures:
    """What the region's wording needs of the course's textures: the mask map's and the colour
    map's alpha (uint8), their samplers and kinds."""

    mask_alpha: np.ndarray
    color_alpha: np.ndarray | None
    mask: Texture
    color: Texture | None


def differences(student: Measured, reference: Measured, maps: Textures, normal: Texture) -> list[Finding]:
    """The measured findings: what ``student`` does that ``reference`` does not, in the
    student's words; each with ``params['tag']``. Only what both fits measured is compared; a
    render that is the reference's through one curve (gain, gamma) is that alone."""
    curve = output_curve(student.raw, reference.raw) if student.raw is not None and reference.raw is not None else None
    if curve is not None and (abs(curve[0] - 1) > 0.1 or abs(curve[1] - 1) > 0.1):  # all else is the reference's, bent
        return [finding("measured", OUTPUT_CURVE, {"tag": "output.curve", "gain": round(curve[0], 2),
                                                   "gamma": round(curve[1], 2)})]
    out: list[Finding] = []

    def add(tag: str, key: str, **params) -> None:
        out.append(finding("measured", key, {"tag": tag, **params}))
    s, r = student.decode, reference.decode
    same_reading = s is not None and r is not None and (s.channels, s.negated, s.remap) == (r.channels, r.negated, r.remap)
    if s is not None and r is not None:
        if s.channels != r.channels:
            names = {a: _CHANNEL[c] for a, c in zip("xyz", s.channels)}
            expected = {"e" + a: _CHANNEL[c] for a, c in zip("xyz", r.channels)}
            add(f"normal.channels:{s.channels}", CHANNELS_GRADIENT if len(s.channels) == 2 else CHANNELS,
                channels=s.channels, **names, **expected)
        negated = "".join(a for a in "xyz" if (a in s.negated) != (a in r.negated))
        if negated:
            add(f"normal.sign:{negated}", SIGN, axes=negated)
        if s.remap != r.remap:
            add("normal.remap", NO_REMAP if r.remap else EXTRA_REMAP)
        ratio = s.strength / r.strength
        if same_reading and not 0.75 <= ratio <= 1.33:
            add("normal.strength", STRENGTH, factor=round(ratio, 2))
        if s.lookup != r.lookup:
            add("normal.texcoord", NORMAL_LOOKUP, lookup=s.lookup, expression=LOOKUPS[s.lookup])
    if student.color_lookup and reference.color_lookup and student.color_lookup != reference.color_lookup:
        add("color.texcoord", COLOR_LOOKUP, lookup=student.color_lookup, expression=LOOKUPS[student.color_lookup])
    out += _ambient(student, reference)
    out += _diffuse(student, reference)

    e, er = student.exponent, reference.exponent
    if same_reading and e and er and student.highlight == reference.highlight and not 0.7 <= e / er <= 1.4:
        add("specular.exponent", EXPONENT, exponent=round(e), reference=round(er))
    if same_reading and student.highlight is not None and reference.highlight is not None:
        out += _highlight(student.highlight, reference.highlight, maps)
    return out


def _ambient(student: Measured, reference: Measured) -> list[Finding]:
    """Ambient missing, or scaled alike against the reference and against the shader's own
    diffuse (a colour map left out, or a changed diffuse, scales one of them only)."""
    if reference.ambient < 0.02 or student.decode is None or reference.decode is None:
        return []
    if student.ambient < 0.15 * reference.ambient:
        return [finding("measured", AMBIENT_MISSING, {"tag": "ambient:missing"})]
    plain = student.ambient / reference.ambient
    relative = plain * reference.response / max(student.response, 1e-6)
    if (plain < 0.75 and relative < 0.75) or (plain > 1.33 and relative > 1.33):
        return [finding("measured", AMBIENT_SCALED, {"tag": "ambient:scaled", "ratio": round(plain, 2)})]
    return []


def _diffuse(student: Measured, reference: Measured) -> list[Finding]:
    """A diffuse law other than the reference's, fitted on the reference's measured normals
    (so only where the student reads the map as the reference does, or where no decode fits)."""
    if student.lights is None or reference.normals is None or reference.decode is None:
        return []
    s, r = student.decode, reference.decode
    if s is not None and (s.channels, s.negated, s.remap, s.lookup) != (r.channels, r.negated, r.remap, r.lookup):
        return []
    theirs = diffuse_law(reference.lights, reference.ambient, reference.normals) if reference.lights is not None else None
    mine = diffuse_law(student.lights, student.ambient, reference.normals)
    if theirs is None or mine is None or mine == theirs:
        return []
    if mine[0] == "h" and theirs[0] == "l":
        return [finding("measured", DIFFUSE_HALF, {"tag": "diffuse.vector:h"})]
    if mine[0] == theirs[0] == "l" and mine[1] - theirs[1] >= 0.1:
        return [finding("measured", DIFFUSE_WRAP, {"tag": "diffuse.wrap", "wrap": mine[1]})]
    return []


def _highlight(student: dict[tuple[bool, bool], bool], reference: dict[tuple[bool, bool], bool],
               maps: Textures) -> list[Finding]:
    if not any(reference.values()) or student == reference:
        return []
    if not any(student.values()):
        return [finding("measured", SPECULAR_MISSING, {"tag": "specular.missing"})]
    where = region(student, maps.mask_alpha, maps.color_alpha)
    if where is None or where == region(reference, maps.mask_alpha, maps.color_alpha):
        return []
    if where != "nowhere":
        return [finding("measured", _REGION_TEXT[where], {"tag": f"specular.region:{where}", "name": maps.mask.sampler})]
    source = mask_source(student)
    tex, alpha = (maps.color, maps.color_alpha) if source == "color" else (maps.mask, maps.mask_alpha)
    if source is None or tex is None or alpha is None or alpha.min() != alpha.max():
        return [finding("measured", REGION_NOWHERE_BOTH, {"tag": "specular.region:nowhere"})]
    return [finding("measured", _NOWHERE[tex.kind], {"tag": "specular.region:nowhere", "name": tex.sampler,
                                                     "value": f"{alpha.min() / 255:g}"})]


def family(tag: str) -> str:
    """What a tag is about: ``specular`` for both of its tags, else the tag before ``:``."""
    head = tag.split(":", 1)[0]
    return "specular" if head.startswith("specular") else head


def merge(existing: list[Finding], measured: list[Finding], mistake_tags: dict[str, frozenset[str]]) -> list[Finding]:
    """``existing`` with the measured findings. A known mistake whose own shader measures a tag
    that this one measures otherwise (the same family, another tag: "no specular" for a
    highlight whose mask is shut) is no name for this render and goes; else the known mistake
    leads, and the measured findings it already says (its own shader's tags) are left out."""
    known = next((f for f in existing if f.kind == "known_mistake"), None)
    theirs = mistake_tags.get(known.mistake or "") if known is not None else None
    if known is None or theirs is None:
        return existing + measured
    mine = {f.tag for f in measured}
    if any(t not in mine and any(family(m) == family(t) for m in mine) for t in theirs):
        return [f for f in existing if f is not known] + measured
    return existing + [f for f in measured if f.tag not in theirs]
