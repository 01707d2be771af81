"""The assignment spec: a model of ``reference_shaders/<name>/assignment.toml`` and its loader.

An assignment is data. Everything the engine needs to know about a homework (scene, textures,
cases, scoring thresholds, calibration bands) is read from its folder; nothing here is specific
to one homework.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from grader.engine import config, similarity
from grader.errors import GraderError

Vec3 = tuple[float, float, float]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Info(_Model):
    name: str
    title: str = ""
    title_ja: str = Field("", description="the title in Japanese: what a student reads on a Japanese page")
    student_file: str
    max_score: float = Field(100.0, gt=0, allow_inf_nan=False, description="the grade's scale; whole hundredths, as grades are shown")

    @field_validator("max_score")
    @classmethod
    def _hundredths(cls, v: float) -> float:
        # every grade and case point is shown to 0.01 and adds up at that precision (metrics.case_points)
        if abs(v * 100 - round(v * 100)) > 1e-6:
            raise ValueError(f"max_score {v:g} is not a whole number of hundredths (e.g. 100, 10, 7.5)")
        return v
    # Read by nothing (the shaders' own #version line rules), kept only so that assignments
    # written before it was dropped still load.
    glsl_version: int | None = Field(None, deprecated=True)


class Shaders(_Model):
    vertex: str
    starter: str
    reference: str


class RenderState(_Model):
    size: tuple[int, int] = (640, 480)
    clear_color: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    depth_test: bool = True
    cull_face: Literal["back", "front", "none"] = "back"
    blend: Literal["none", "alpha"] = "none"  # "alpha": src_alpha, one_minus_src_alpha
    fragment_output: str = "fc"


class Camera(_Model):
    eye: Vec3
    center: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fovy: float = Field(gt=0, lt=3.14159, description="radians")
    near: float = Field(gt=0)
    far: float = Field(gt=0)


class Animation(_Model):
    axis: Vec3 = (0.0, 1.0, 0.0)
    radians_per_cycle: float = 0.0


class Mesh(_Model):
    kind: Literal["sphere"] = "sphere"
    radius: float = 1.0
    slices: int = Field(64, ge=3, le=4096)
    stacks: int = Field(32, ge=2, le=4096)
    pi: float = 3.141592653589793
    attributes: dict[str, Literal["position", "normal", "texcoord"]]


class Texture(_Model):
    sampler: str
    unit: int = Field(ge=0, le=15)
    # "gradient_from_height": Blinn's (b_u, b_v) from the height map; "normalization_cube": a
    # samplerCube whose texels hold their own direction, built at face_size (no image)
    kind: Literal["color", "normal_from_height", "height", "gradient_from_height", "normalization_cube"]
    file: str | None = None
    builtin: str | None = None  # required for every kind with an image
    nz: float = 10.0
    face_size: int | None = Field(None, ge=1, le=1024, description="normalization cube map: texels per face edge")
    filter: Literal["linear", "nearest"] = "linear"
    wrap: Literal["repeat", "clamp_to_edge", "mirrored_repeat"] = "repeat"
    rows: Literal["file_order", "flipped"] = "file_order"  # the course's loader uploads rows in file order
    # Other names the course's materials give this sampler (the lecture slide's ``nmap`` for the
    # program's ``normal``): a student who writes one hears which name the program binds.
    aliases: list[str] = Field([], description="other names of this sampler in the course's materials (the slides)")

    @property
    def is_cube(self) -> bool:
        return self.kind == "normalization_cube"

    @model_validator(mode="after")
    def _source(self) -> Texture:
        if self.is_cube and self.face_size is None:
            raise ValueError("a normalization_cube texture needs face_size")
        if not self.is_cube and self.builtin is None:
            raise ValueError(f"a {self.kind} texture needs builtin (the procedural stand-in)")
        return self


class TextureOverride(_Model):
    nz: float | None = Field(None, description="normal-map z factor (bump strength) for this case")
    alpha: float | None = Field(None, ge=0, le=1, description="constant alpha instead of the height")
    builtin: str | None = Field(None, description="use this built-in image instead (stress: step edges, noise)")
    noise_lsb: int = Field(0, ge=0, le=16, description="add uniform integer noise of +-this many LSB to the uploaded RGB texels")
    seed: int = 0
    # the measurement's own images (grader/engine/measure.py, docs/FEEDBACK.md): set by the
    # measurement's cases, never in a spec's
    probe: Literal["decode", "gloss", "region"] | None = Field(None, description="the measurement's probe image of this kind instead")


class Case(_Model):
    name: str
    # what a student reads above the case's pictures (never the internal name), in English and Japanese
    title: str = Field("", description="the case's title for students (English)")
    title_ja: str = Field("", description="the case's title for students (Japanese)")
    t: float
    visible: bool = True
    vertex: str | None = None
    textures: dict[str, TextureOverride] = {}
    tilt_deg: float = Field(0.0, description="model tilt about the x axis before the spin (90 shows a pole)")
    angle_offset_deg: float = Field(0.0, description="spin angle in degrees added to the animation's at t (a pose by its angle, or jitter)")
    # The case's share of the grade against the other cases' (docs/TRADEOFF.md): a condition
    # (a light, a texture override) drawn at more poses than another keeps the rubric's weight.
    weight: float = Field(1.0, gt=0, allow_inf_nan=False, description="this case's weight: its share of the grade is weight over all weights")
    uniforms: dict[str, int | float | list[float]] = Field({}, description="values for uniforms the program declares")
    # "atlas": a texture-space case (docs/TRADEOFF.md). The mesh is drawn with the varyings its
    # ``vertex`` shader computes for this case's pose, but that shader places each vertex at its
    # texture coordinate (gl_Position = vec4(tc * 2.0 - 1.0, 0.0, 1.0)), so every texel of the
    # surface, front and back, is shaded once; no culling, no depth test, drawn at ``size``.
    kind: Literal["pose", "atlas"] = "pose"
    size: tuple[int, int] | None = Field(None, description="atlas only: render size (default: the first 2-D texture's)")
    # A pose drawn at a share of the render size, its SSIM window and high-pass scaled alike, so it
    # measures what a full-size case measures on a coarser picture (docs/TRADEOFF.md: at 0.5 the
    # grade over the whole spin moves 0.1 points on average, 1.07 at most): a cheap extra pose.
    scale: float = Field(1.0, gt=0, le=1, description="pose only: render at this share of the render size")

    @model_validator(mode="after")
    def _atlas(self) -> Case:
        if self.kind == "atlas" and not self.vertex:
            raise ValueError(f"atlas case {self.name!r} needs vertex: a vertex shader that places vertices at their texture coordinate")
        if self.size is not None and (self.kind != "atlas" or min(self.size) < 1):
            raise ValueError(f"case {self.name!r}: size is for atlas cases only, and positive")
        if self.scale != 1.0 and self.kind == "atlas":
            raise ValueError(f"case {self.name!r}: scale is for pose cases (an atlas case has size)")
        return self

    @property
    def is_atlas(self) -> bool:
        return self.kind == "atlas"


class Scoring(_Model):
    metric: str = "ssim+low"  # the similarity behind a case's score: a name in grader.engine.similarity
    ssim_sigma: float = 1.5
    ssim_percentile: float = 5.0
    highpass_sigma: float = 2.0
    relief_credit: float = Field(0.6, ge=0, le=1)
    # relief credit only for a render that changes when the light moves (docs/FEEDBACK.md); off
    # where the assignment's feature is not shading (a decal's discs are progress even unlit)
    relief_needs_light: bool = True
    flip: bool = True  # FLIP mean for visible cases when a report asks for it (it is slow)

    @field_validator("metric")
    @classmethod
    def _registered(cls, v: str) -> str:
        if v not in similarity.METRICS:
            raise ValueError(f"unknown metric {v!r}; known: {', '.join(similarity.names())}")
        return v


class Grading(_Model):
    zero_at: float = 0.05
    full_at: float = 0.97
    # "case": each case ramped, then the weighted mean (a case earns at most its share); "mean":
    # the weighted mean of case scores ramped once (metrics.points).
    ramp: Literal["case", "mean"] = "case"

    @field_validator("full_at")
    @classmethod
    def _ordered(cls, v: float, info) -> float:
        if v <= info.data.get("zero_at", 0.0):
            raise ValueError("full_at must be above zero_at")
        return v


class Iteration(_Model):
    """A reference that iterates: ``grader tradeoff`` reports its error against iterations."""

    uniform: str  # the int uniform holding the iteration count
    values: list[int]
    gold: int


class Band(_Model):
    """Expected grade band of one calibration shader, in points."""

    file: str
    low: float
    high: float
    why: str = ""
    # a known-bad shader is a known mistake (grader/engine/findings.py): what a student whose
    # render looks like it reads, in English and Japanese
    hint: str = ""
    hint_ja: str = ""
    unlit: bool = False  # the mistake shows a texture with no lighting


class Calibration(_Model):
    margin: float = 10.0  # points between the worst known-good and the best known-bad
    shaders: list[Band] = []


class Probe(_Model):
    """The measurement's scene (docs/FEEDBACK.md, "Measured findings"): the graded program draws
    a square facing the eye, every vertex at one eye-space point (so the view vector is the
    same everywhere), with the light uniform of the vertex shader set to the probe's lights, and
    the maps named here replaced with the measurement's images."""

    light: str = Field(description="the vertex shader's light uniform (vec3, eye space)")
    light_kind: Literal["direction", "position"] = Field("direction", description="a direction, or a point light's position")
    normal: str = Field(description="sampler of the normal map (normal_from_height) or gradient map (gradient_from_height)")
    color: str | None = Field(None, description="sampler of the colour map")
    region: str | None = Field(None, description="sampler whose alpha holds the height: the highlight's mask (sea where 0)")


class Spec(_Model):
    assignment: Info
    shaders: Shaders
    render: RenderState = RenderState()
    camera: Camera
    animation: Animation = Animation()
    mesh: Mesh
    uniforms: dict[str, Literal["modelview", "normal_matrix", "modelview_projection", "projection"]]
    textures: list[Texture] = []
    cases: list[Case]
    scoring: Scoring = Scoring()
    grading: Grading = Grading()
    iteration: Iteration | None = None
    probe: Probe | None = None

    @model_validator(mode="after")
    def _probe_maps(self) -> Spec:
        p = self.probe
        if p is None:
            return self
        kinds = {t.sampler: t.kind for t in self.textures}
        wanted: list[tuple[str, tuple[str, ...]]] = [(p.normal, ("normal_from_height", "gradient_from_height"))]
        if p.color:
            wanted.append((p.color, ("color",)))
        if p.region:
            wanted.append((p.region, ("normal_from_height", "gradient_from_height", "height")))
        for sampler, allowed in wanted:
            if kinds.get(sampler) not in allowed:
                raise ValueError(f"probe: sampler {sampler!r} must be a texture of kind {' or '.join(allowed)}")
        if p.light in self.uniforms:
            raise ValueError(f"probe: light {p.light!r} is a matrix uniform, not the light's")
        semantics = set(self.uniforms.values())
        if not {"modelview", "modelview_projection"} <= semantics or \
                not {"position", "normal", "texcoord"} <= set(self.mesh.attributes.values()):
            raise ValueError("probe: needs the modelview and modelview_projection uniforms and the position, normal and "
                             "texcoord attributes (it draws its square through them)")
        return self

    @field_validator("cases")
    @classmethod
    def _unique_names(cls, cases: list[Case]) -> list[Case]:
        names = [c.name for c in cases]
        if len(set(names)) != len(names):
            raise ValueError("case names must be unique")
        if not cases:
            raise ValueError("an assignment needs at least one case")
        return cases

    @field_validator("textures")
    @classmethod
    def _aliases(cls, textures: list[Texture]) -> list[Texture]:
        samplers = [t.sampler for t in textures]
        aliases = [a for t in textures for a in t.aliases]
        for alias in aliases:
            if not alias.isidentifier() or alias in samplers or aliases.count(alias) > 1:
                raise ValueError(f"texture alias {alias!r}: an alias is a GLSL name, given once, and not a sampler's name")
        return textures


class Assignment:
    """A loaded assignment: its spec plus the folder it came from."""

    def __init__(self, folder: Path, spec: Spec, calibration: Calibration, loaded_as: str | None = None):
        self.folder = folder
        self.spec = spec
        self.calibration = calibration
        # the name or folder :func:`load` was given: what a pool's task names to grade for it
        self.loaded_as = loaded_as or spec.assignment.name

    @property
    def name(self) -> str:
        return self.spec.assignment.name

    def read(self, relative: str) -> str:
        return (self.folder / relative).read_text(encoding="utf-8")

    def vertex_source(self, case: Case | None = None) -> str:
        return self.read(case.vertex if case and case.vertex else self.spec.shaders.vertex)

    def texture(self, sampler: str) -> Texture:
        for tex in self.spec.textures:
            if tex.sampler == sampler:
                return tex
        raise KeyError(sampler)

    def fingerprint(self) -> str:
        """Hash of every file of the assignment folder that shapes a reference render or a grade."""
        digest = hashlib.sha256()
        for path in sorted(self.folder.rglob("*")):
            if path.is_file() and "goldens" not in path.parts and path.suffix in {".toml", ".vert", ".frag", ".glsl"}:
                digest.update(str(path.relative_to(self.folder)).encode())
                digest.update(path.read_bytes())
        return digest.hexdigest()


class UnknownAssignment(GraderError, FileNotFoundError):
    """No installed assignment (nor folder) of that name."""


class SpecError(GraderError, ValueError):
    """An assignment's ``assignment.toml`` or calibration file does not parse or validate: the
    file and what is wrong with it, for the instructor who edited it."""


def shaders_roots() -> list[Path]:
    """Folders holding one sub-folder per assignment, searched in order (the first folder that
    has a name wins): each folder of ``GRADER_ASSIGNMENTS`` (``os.pathsep``-separated), which add
    assignments or override installed ones of the same name, then the installed set: the wheel
    ships ``reference_shaders/`` inside the package (see setup.py); a checkout has it beside
    the package."""
    installed = _installed_root()
    return config.assignment_folders() + ([installed] if installed is not None else [])


@functools.cache
def _installed_root() -> Path | None:
    """The installed set's folder: where this file is, which does not move while it runs (found
    once: the catalogue asks for the roots on every request)."""
    package = Path(__file__).resolve().parent.parent  # grader/
    return next((c for c in (package / "reference_shaders", package.parent / "reference_shaders") if c.is_dir()), None)


def shaders_root() -> Path:
    """Where a new assignment is made: the first of :func:`shaders_roots`."""
    roots = shaders_roots()
    return roots[0] if roots else Path(__file__).resolve().parent.parent.parent / "reference_shaders"


def _folder(name: str) -> Path | None:
    for root in shaders_roots():
        if (root / name / "assignment.toml").is_file():
            return root / name
    return None


def available() -> list[str]:
    names = {p.name for root in shaders_roots() if root.is_dir() for p in root.iterdir() if (p / "assignment.toml").is_file()}
    return sorted(names)


def catalogue() -> list[Assignment]:
    """Every installed assignment whose spec loads, by name. One whose spec does not load is
    left out (and logged): a typo in one assignment must not take every page that lists them
    down; uploads to it are refused by name (the service's ``gradable_assignment``)."""
    out = []
    for name in available():
        try:
            out.append(load(name))
        except SpecError as exc:
            logging.getLogger("grader").error("assignment %s left out: %s", name, exc)
    return out


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load(name_or_folder: str | Path, overrides: dict | None = None) -> Assignment:
    """Load an assignment by name (under :func:`shaders_roots`) or from a folder path.

    ``overrides`` is merged into the spec's TOML data before validation (lists, such as
    ``cases``, are replaced whole): how sweeps and stress runs vary one thing at a time.
    """
    folder = Path(name_or_folder)
    if not (folder / "assignment.toml").is_file():
        folder = _folder(str(name_or_folder)) or Path(str(name_or_folder))
    spec_file = folder / "assignment.toml"
    if not spec_file.is_file():
        known = ", ".join(available()) or "none"
        raise UnknownAssignment(f"no assignment {str(name_or_folder)!r} (installed: {known})")
    try:
        with spec_file.open("rb") as fh:
            data = tomllib.load(fh)
        spec = Spec.model_validate(_merge(data, overrides) if overrides else data)
    except (tomllib.TOMLDecodeError, ValueError) as exc:  # pydantic's ValidationError is a ValueError
        raise SpecError(f"{spec_file}: {exc}") from exc
    cal_file = folder / "calibration" / "calibration.toml"
    calibration = Calibration()
    if cal_file.is_file():
        try:
            with cal_file.open("rb") as fh:
                calibration = Calibration.model_validate(tomllib.load(fh))
        except (tomllib.TOMLDecodeError, ValueError) as exc:
            raise SpecError(f"{cal_file}: {exc}") from exc
    return Assignment(folder.resolve(), spec, calibration, str(name_or_folder))
