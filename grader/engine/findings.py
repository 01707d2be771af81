"""Findings: what a render and a linked program say about a submission, in the student's words.

Four sources, each cheap next to a grade (see docs/FEEDBACK.md for the tests and their numbers):

* **known mistakes**: every ``calibration/bad/*.frag`` of an assignment is a mistake a class
  really makes, with a hint in ``calibration.toml``. The worker keeps each mistake's render of
  every case next to the reference's, downsampled (:data:`DOWNSAMPLE`) to luma; a submission that
  is not full marks is compared with them (:func:`match`);
* **the linked program**: an assignment input the reference reads and the submission never does
  (a sampler that is not an active uniform; a vertex output whose probe uniform is optimised
  out, :func:`probe_vertex`), and a uniform the submission declares that the scene never sets;
* **the frame's values**: non-finite and (with a range check) out-of-range pixels, with where;
* **unlit**: a render that does not change when only the light moves (:func:`light_changed`).

Pure functions on arrays and names; :mod:`grader.engine.finder` drives them with the renderer.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import cv2
import numpy as np

from grader import i18n
from grader.engine import explain, intake
from grader.engine import metrics as score
from grader.engine.result import Finding
from grader.i18n import N_

DOWNSAMPLE = 4  # the comparison's pixels: 4x4 blocks of the crop, averaged (INTER_AREA)
MATCH_SSIM = 0.98  # a case is evidence for a mistake when the low-res SSIM to its render reaches this...
CLOSER_BY = 0.02  # ...and beats the SSIM to the reference by this much
INFORMATIVE = 0.98  # a mistake's case counts only where its render differs from the reference's (SSIM below this)
CANDIDATES = 2  # mistakes given the SSIM test: the nearest by mean squared difference
UNLIT_CHANGE = 0.05  # unlit: the render moved less than this share of the reference's change under the probe light...
UNLIT_FLOOR = 0.5 / 255  # ...or less than half an 8-bit step on average


# --- the comparison's pictures -----------------------------------------------------------------

def small(image: np.ndarray) -> np.ndarray:
    """An image (or mask, as float) in 4x4 block means: the size every comparison uses."""
    h, w = image.shape[:2]
    return cv2.resize(image, (max(w // DOWNSAMPLE, 1), max(h // DOWNSAMPLE, 1)), interpolation=cv2.INTER_AREA)


def small_luma(rgb8: np.ndarray) -> np.ndarray:
    """The comparison's picture of an 8-bit RGB crop: 4x4 block means of the colours (rounded
    to 8 bits, as OpenCV does for uint8), then Rec. 709 luma in [0, 1] (float32). Downsampling
    first is far cheaper than luma of the whole crop."""
    return score.luma8(small(rgb8))


def small_mask(coverage: np.ndarray) -> np.ndarray:
    """Blocks wholly inside ``coverage``: where a comparison looks (no silhouette edges)."""
    return small(coverage.astype(np.float32)) >= np.float32(0.999)


@dataclass
class Picture:
    """One prepared low-res luma picture of a case: values on the mask, SSIM moments."""

    values: np.ndarray  # flat values on the case's mask
    moments: score.Moments

    @classmethod
    def of(cls, lum_small: np.ndarray, idx: np.ndarray) -> Picture:
        return cls(np.take(lum_small, idx), score.Moments.of(lum_small, score.gaussian_kernel(1.5), 1.0))

    def ssim(self, student: Student) -> float:
        """Mean SSIM of ``student`` against this picture on the mask (Wang et al. 2004, as
        :meth:`metrics.Moments.ssim_map`), reusing the student's own moments: one blur a pair."""
        m = self.moments
        c1, c2 = score.ssim_constants(m.data_range)
        cov = score._blur(student.centred * m.centred, m.kernel) - student.mean * m.mean
        mu = student.mean + np.float32(m.data_range / 2)
        num = (mu * m.two_mean + c1) * (2 * cov + c2)
        den = (mu * mu + m.mean2_c1) * (student.var + m.var_c2)
        return float(np.take(num / den, student.idx).mean(dtype=np.float64))


@dataclass
class Student:
    """A submission's low-res picture of one case, with the moments every pair shares."""

    centred: np.ndarray
    mean: np.ndarray
    var: np.ndarray
    idx: np.ndarray
    values: np.ndarray

    @classmethod
    def of(cls, lum_small: np.ndarray, idx: np.ndarray) -> Student:
        k = score.gaussian_kernel(1.5)
        c = np.ascontiguousarray(lum_small, dtype=np.float32) - np.float32(0.5)
        mean = score._blur(c, k)
        return cls(c, mean, score._blur(c * c, k) - mean * mean, idx, np.take(lum_small, idx))


@dataclass
class Mistake:
    """A known mistake: its id (the calibration file's stem without ``bNN_``) and hints."""

    id: str
    hint: str
    hint_ja: str
    unlit: bool = False  # the mistake shows a texture with no lighting


@dataclass
class CaseSide:
    """The prepared pictures of one case: the reference's, each mistake's, the probe's."""

    idx: np.ndarray  # flat indices of the low-res mask
    reference: Picture
    mistakes: dict[str, Picture] = field(default_factory=dict)
    informative: dict[str, bool] = field(default_factory=dict)  # mistake id -> differs from the reference here
    reference_change: float | None = None  # mean |probe - reference| on the mask; None: no probe for this case
    stack: np.ndarray | None = None  # (mistakes + 1, mask pixels): each mistake's values, the reference's last
    stack_sq: np.ndarray | None = None  # their squared norms

    def distances(self, values: np.ndarray) -> np.ndarray:
        """Mean squared difference of ``values`` to each mistake (in order) and the reference (last)."""
        d = self.stack_sq - 2.0 * (self.stack @ values) + float(np.dot(values, values))
        return d / max(values.size, 1)

    @classmethod
    def of(cls, reference_small: np.ndarray, mask: np.ndarray, mistakes: dict[str, np.ndarray],
           probe_small: np.ndarray | None = None) -> CaseSide:
        idx = np.flatnonzero(mask)
        side = cls(idx, Picture.of(reference_small, idx))
        for mid, m in mistakes.items():
            side.mistakes[mid] = Picture.of(m, idx)
            side.informative[mid] = side.reference.ssim(Student.of(m, idx)) < INFORMATIVE
        rows = [p.values for p in side.mistakes.values()] + [side.reference.values]
        side.stack = np.ascontiguousarray(np.stack(rows), dtype=np.float64)
        side.stack_sq = np.einsum("ij,ij->i", side.stack, side.stack)
        if probe_small is not None and idx.size:
            side.reference_change = float(np.abs(np.take(probe_small, idx) - side.reference.values).mean())
        return side


def mistake_id(stem: str) -> str:
    """``b05_flipped_y`` -> ``flipped_y``."""
    return re.sub(r"^b\d+_", "", stem)


# --- matching ---------------------------------------------------------------------------------

@dataclass
class Match:
    mistake: str
    cases: list[str]  # every case that was evidence, hidden ones included (the caller splits them)
    ssim: float  # mean low-res SSIM to the mistake over those cases


def match(students: Sequence[np.ndarray | None], sides: list[CaseSide], names: list[str]) -> Match | None:
    """The known mistake the student's renders (low-res luma per case, None for an empty one)
    look like, or None. A case is evidence for mistake m when the render's SSIM to m's render
    reaches :data:`MATCH_SSIM` and beats its SSIM to the reference by :data:`CLOSER_BY`; m is
    named when more than half of the cases where m differs from the reference are evidence.
    The mistakes nearest in mean squared difference (at most :data:`CANDIDATES`, each nearer
    than the reference) get the SSIM test, nearest first; the first that passes is named."""
    ids = list(sides[0].mistakes) if sides else []
    if not ids:
        return None
    cases = [(k, Student.of(s, side.idx), side) for k, (s, side) in enumerate(zip(students, sides))
             if s is not None and side.idx.size and side.stack is not None]
    if not cases:
        return None
    dist = cast(np.ndarray, sum(side.distances(st.values.astype(np.float64)) for _k, st, side in cases))
    ref_ssim: dict[int, float] = {}  # case -> the render's SSIM to the reference, computed once
    for j in np.argsort(dist[:-1])[:CANDIDATES]:
        if dist[j] >= dist[-1]:
            break
        mid = ids[j]
        informative = [(k, st, side) for k, st, side in cases if side.informative.get(mid)]
        need = len(informative) // 2 + 1
        hits: list[str] = []
        ssims: list[float] = []
        for n, (k, st, side) in enumerate(informative):
            if len(hits) + len(informative) - n < need:  # a majority is out of reach
                break
            sm = side.mistakes[mid].ssim(st)
            if sm < MATCH_SSIM:
                continue
            if k not in ref_ssim:
                ref_ssim[k] = side.reference.ssim(st)
            if sm - ref_ssim[k] >= CLOSER_BY:
                hits.append(names[k])
                ssims.append(sm)
        if informative and len(hits) >= need:
            return Match(mid, hits, float(np.mean(ssims)))
    return None


def light_changed(student_small: np.ndarray, probe_small: np.ndarray, side: CaseSide) -> bool:
    """Whether the render moved when only the light did (the probe): by at least
    :data:`UNLIT_CHANGE` of the reference's own change and half an 8-bit step."""
    if side.reference_change is None or not side.idx.size:
        return True
    change = float(np.abs(np.take(probe_small, side.idx) - np.take(student_small, side.idx)).mean())
    return change >= max(UNLIT_CHANGE * side.reference_change, UNLIT_FLOOR)


# --- the linked program -----------------------------------------------------------------------

PROBE_PREFIX = "grader_probe_"
_UNIFORM_DECL = re.compile(r"\buniform\s+(?:(?:highp|mediump|lowp)\s+)?\w+\s+(\w+)")
_VERSION = re.compile(r"^\s*#\s*version[^\n]*", re.M)
_INTEGER_TYPES = re.compile(r"^(u?int|[iu]vec[234]|bool|bvec[234])$")


def probe_vertex(vertex_text: str) -> str | None:
    """A vertex shader with the same outputs as ``vertex_text``, each copied from its own
    uniform ``grader_probe_<name>``. Linked with a fragment shader, the probe uniforms that stay
    active name the inputs the fragment shader reads (an unread input is optimised out, and its
    uniform with it). None when the shader has no outputs to probe."""
    outs = intake_outputs(vertex_text)
    if not outs:
        return None
    version = _VERSION.search(score_free_comments(vertex_text))
    lines = [version.group(0).strip() if version else "#version 410 core"]
    for name, typ in outs.items():
        flat = "flat " if _INTEGER_TYPES.match(typ) else ""
        lines += [f"uniform {typ} {PROBE_PREFIX}{name};", f"{flat}out {typ} {name};"]
    body = " ".join(f"{name} = {PROBE_PREFIX}{name};" for name in outs)
    lines.append(f"void main() {{ {body} gl_Position = vec4(0.0, 0.0, 0.0, 1.0); }}")
    return "\n".join(lines) + "\n"


def intake_outputs(vertex_text: str) -> dict[str, str]:
    return {name: typ for name, (typ, _line) in intake.stage_io(vertex_text, "out").items() if not typ.endswith("[]")}


def score_free_comments(text: str) -> str:
    return intake.strip_comments(text)


def declared_uniforms(text: str) -> set[str]:
    """Names of the uniforms a shader's text declares (comments ignored)."""
    return set(_UNIFORM_DECL.findall(score_free_comments(text)))


def read_inputs(members) -> set[str]:
    """The vertex outputs a probe-linked program reads (see :func:`probe_vertex`)."""
    return {m[len(PROBE_PREFIX):] for m in members if m.startswith(PROBE_PREFIX)}


_SAMPLER_TYPES = frozenset({
    0x8B5D, 0x8B5E, 0x8B5F, 0x8B60, 0x8B61, 0x8B62, 0x8B63, 0x8B64, 0x8DC0, 0x8DC1, 0x8DC2, 0x8DC4, 0x8DC5,
    0x8DC9, 0x8DCA, 0x8DCB, 0x8DCC, 0x8DCD, 0x8DCE, 0x8DCF, 0x8DD0, 0x8DD1, 0x8DD2, 0x8DD3, 0x8DD4, 0x8DD5,
    0x8DD6, 0x8DD7, 0x8DD8, 0x900C, 0x900D, 0x900E, 0x900F, 0x9108, 0x9109, 0x910A, 0x910B, 0x910C, 0x910D})


def is_sampler(uniform) -> bool:
    return getattr(uniform, "gl_type", None) in _SAMPLER_TYPES


# --- messages ---------------------------------------------------------------------------------

# An unread sampler is named by its role: the spec's texture kind.
_UNREAD_TEXTURE = {
    "color": N_("Your shader never reads the colour map (`%(name)s`)."),
    "normal_from_height": N_("Your shader never reads the normal map (`%(name)s`)."),
    "height": N_("Your shader never reads the height map (`%(name)s`)."),
    "gradient_from_height": N_("Your shader never reads the gradient map (`%(name)s`)."),
    "normalization_cube": N_("Your shader never reads the normalization cube map (`%(name)s`)."),
}
UNREAD_TEXTURE_OTHER = N_("Your shader never reads the texture `%(name)s`.")
UNREAD_INPUT = N_("Your shader never reads `%(name)s`, which the vertex shader provides.")
UNSET_SAMPLER = N_("Uniform `%(name)s` is not set by the course program: as a sampler it reads texture unit 0 "
                   "(`%(texture)s`).")
UNSET_SAMPLER_EMPTY = N_("Uniform `%(name)s` is not set by the course program: as a sampler it reads texture "
                         "unit 0, where the course program binds nothing.")
UNSET_VALUE = N_("Uniform `%(name)s` is not set by the course program: its value is always 0.")
NONFINITE = N_("Some pixels came out NaN or infinite (%(where)s): look for normalize() of a zero vector, a "
               "division by zero, or pow() / sqrt() of a negative number.")
OUT_OF_RANGE = N_("Some pixels are written outside [0, 1] (%(where)s): the screen clamps them, so what shows "
                  "is not what the formula gives.")
UNLIT = N_("Your render does not change when the light moves: it shows a texture with no lighting, which earns "
           "no credit for relief.")
HIDDEN_CASES = N_("%(n)s hidden case")
HIDDEN_CASES_PLURAL = N_("%(n)s hidden cases")


def unread_texture_text(kind: str) -> str:
    return _UNREAD_TEXTURE.get(kind, UNREAD_TEXTURE_OTHER)


def where(cases: list[str], hidden: int, lang: str | None = None) -> str:
    """``front, sea-highlight and 1 hidden case``-style text: visible names, hidden counted."""
    tr = cast("i18n._Translator", i18n.translator(lang))
    parts = list(cases)
    if hidden:
        parts.append(tr.ngettext(HIDDEN_CASES, HIDDEN_CASES_PLURAL, hidden) % {"n": hidden})
    return ", ".join(parts)


def finding(kind: str, key: str, params: dict | None = None, *, cases: Sequence[str] = (), hidden: int = 0,
            mistake: str | None = None, message: str | None = None, message_ja: str | None = None) -> Finding:
    """A :class:`Finding` with its English message (``key`` % ``params``, with ``%(where)s``
    filled from the cases) and its Japanese one where the catalogue (or the data) has it."""
    params = dict(params or {})

    def text(lang):
        p = dict(params)
        if "%(where)s" in key:
            p["where"] = where(list(cases), hidden, lang)
        return i18n.translator(lang)(key) % p
    en = message if message is not None else text(None)
    if message_ja is None and message is None:
        ja = text("ja")
        message_ja = ja if ja != en else None
    return Finding(kind=kind, mistake=mistake, message=en, message_ja=message_ja, key=key if message is None else None,
                   params=params, cases=list(cases), hidden_cases=hidden)


def split_cases(names: list[str], visible: dict[str, bool]) -> tuple[list[str], int]:
    """Visible case names (in order) and the number of hidden ones: a hidden case is never named."""
    shown = [n for n in names if visible.get(n)]
    return shown, sum(1 for n in names if not visible.get(n))


CORE_PROFILE = N_("Line %(line)s uses %(name)s, which Mesa (the grader) accepts in a core shader but a strict core "
                  "profile, as on macOS, refuses: the shader may not compile there. Its core form is %(core)s.")
CORE_PROFILE_OUTPUT = N_("Line %(line)s writes %(name)s, which Mesa (the grader) accepts in a core shader but a strict "
                         "core profile, as on macOS, refuses: the shader may not compile there. Declare an output "
                         "of your own (out vec4 %(output)s;) and write to that instead.")


def core_profile_findings(text: str, output: str) -> list[Finding]:
    """A finding for each construct of old GLSL that the shader uses although Mesa grades it
    (``texture2D``, ``gl_FragColor``, ``varying``): the course's program also runs on macOS,
    whose strict core profile refuses them, so a student hears it here rather than there.
    ``output`` is the assignment's fragment output (its spec), named as the core form."""
    out = []
    for name, core, line in explain.core_profile_uses(text):
        params = {"name": name, "core": core, "line": line, "output": output}
        out.append(finding("core_profile", CORE_PROFILE_OUTPUT if name.startswith("gl_Frag") else CORE_PROFILE, params))
    return out
