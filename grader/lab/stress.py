"""``grader stress``: numerical stability on stiff and extreme cases, and score stability.

The extreme cases live in the assignment's ``stress.toml`` (poles facing the camera, grazing and
back light, bump strength from 0.1 to 1e4, step-edge and noise height maps, shininess 1 to 1e4,
16x16 to 2048x1536 renders). Each is graded like a normal case against the reference rendered
under the same case, with non-finite and out-of-range pixels counted. Metric edge cases (a render
that is all background, constant, or all NaN) and score stability under +-0.5 degree pose jitter
and +-1 LSB texture noise complete the picture.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections import defaultdict
from dataclasses import dataclass

from grader.engine import assignment as assignment_mod
from grader.engine.result import Result, Status
from grader.lab.spin import case_matrix, spin_gold
from grader.sandbox import PoolConfig, WorkerPool

STRESS_TIMEOUT_S = 60.0  # CPU seconds per submission: extreme cases (2048x1536, 1e4 shininess) are slow by design
MAX_STABLE_DELTA = 1.0  # points a calibration shader's grade may move under jitter and noise


@dataclass
class StressRow:
    case: str
    status: str
    score: float
    nonfinite_px: int
    out_of_range_px: int
    reference_nonfinite_px: int
    footprint_px: int
    note: str = ""

    @property
    def finite(self) -> bool:
        return math.isfinite(self.score)


def load_cases(a: assignment_mod.Assignment) -> list[dict]:
    path = a.folder / "stress.toml"
    if not path.is_file():
        return []
    with path.open("rb") as fh:
        return tomllib.load(fh).get("cases", [])


def _pool(a: assignment_mod.Assignment, assets: str | None, cases: list[dict], size=None, **over) -> WorkerPool:
    overrides = {"cases": cases, **over}
    return WorkerPool(PoolConfig(assignment=a.loaded_as, assets=assets, workers=1, size=size, timeout_s=STRESS_TIMEOUT_S,
                                 overrides=json.dumps(overrides)))


def extreme_cases(a: assignment_mod.Assignment, shader: bytes, assets: str | None = None) -> list[StressRow]:
    """Grade ``shader`` on every stress case (grouped by render size, one warm worker each)."""
    by_size: dict[tuple | None, list[dict]] = defaultdict(list)
    for c in load_cases(a):
        by_size[tuple(c["size"]) if "size" in c else None].append(c)
    rows = []
    for size, cases in by_size.items():
        plain = [{k: v for k, v in c.items() if k not in ("size", "replace")} for c in cases]
        with _pool(a, assets, plain, size=size) as pool:
            base = pool.grade(shader, range_check=True).result
            for spec_case, case in zip(cases, plain):
                r, note = base, ""
                if spec_case.get("replace"):
                    data = shader
                    for old, new in spec_case["replace"]:
                        if old.encode() in data:
                            data = data.replace(old.encode(), new.encode())
                        else:
                            note = f"'{old}' is not in the shader: left unchanged"
                    r = pool.grade(data, range_check=True).result
                rows.append(_row(case["name"], r, note))
    return rows


def _row(name: str, r: Result, note: str) -> StressRow:
    c = next((c for c in r.cases if c.name == name), None)
    if c is None:
        return StressRow(name, r.status.value, r.score, 0, 0, 0, 0, r.message)
    return StressRow(name, r.status.value, c.score * r.max_score, c.nonfinite_pixels, c.out_of_range_pixels,
                     c.excluded_px, c.footprint_px, note)


# Bodies of main() writing the fragment output ({out}); they read nothing from the vertex shader,
# so they link with every assignment's.
EDGE_SHADERS = {
    "all background (discard)": "discard;",
    "constant grey": "{out} = vec4(0.5);",
    "all NaN": "{out} = vec4(sqrt(-1.0 - gl_FragCoord.x));",
    "all +Inf": "{out} = vec4(1.0 / (gl_FragCoord.x - gl_FragCoord.x + 0.0)) * 1e38 * 1e38;",
}


def edge_shader(body: str, output: str = "fc") -> str:
    return f"#version 410 core\nout vec4 {output};\nvoid main() {{ {body.format(out=output)} }}\n"


def metric_edges(a: assignment_mod.Assignment, assets: str | None = None) -> list[tuple[str, Result]]:
    """Renders the metrics must survive: the score stays finite, in range, and near zero."""
    output = a.spec.render.fragment_output
    with WorkerPool(PoolConfig(assignment=a.loaded_as, assets=assets, workers=1)) as pool:
        return [(name, pool.grade(edge_shader(body, output).encode()).result) for name, body in EDGE_SHADERS.items()]


def stability(a: assignment_mod.Assignment, assets: str | None = None, files: list[str] | None = None,
              jitter_deg: float = 0.5, noise_lsb: int = 1, spin: int = 24) -> list[dict]:
    """Grade change of calibration shaders under pose jitter and texture noise (points), and how
    much of it the grader adds (``excess``).

    A perturbation can change how right a shader is: +-1 LSB on the normal map leaves a shader
    that normalizes the fetched normal where it was, but one that does not (``g01_no_normalize``)
    has its highlight off by up to 40 % wherever the highlight is, so its grade over the whole spin
    (docs/TRADEOFF.md, :func:`grader.lab.spin.spin_gold`) drops by itself. What the grader must
    not do is move a grade *more* than that: ``excess`` is |change of the grade - change of the
    pose-free grade| (``spin`` angles per condition; 0 skips it, and ``excess`` is the change).
    A pose jitter changes no pose-free grade, so there the excess is the change."""
    files = files or [b.file for b in a.calibration.shaders]
    subs = {f: (a.folder / "calibration" / f).read_bytes() for f in files}
    base = [c.model_dump(exclude_defaults=True) for c in a.spec.cases]

    def with_(**kw):
        out = []
        for c in base:
            c = dict(c)
            if "angle_offset_deg" in kw:
                c["angle_offset_deg"] = c.get("angle_offset_deg", 0.0) + kw["angle_offset_deg"]  # jitter about its own pose
            if "noise_lsb" in kw:
                tex = {t.sampler: dict(c.get("textures", {}).get(t.sampler, {})) for t in a.spec.textures}
                for o in tex.values():
                    o.update(noise_lsb=kw["noise_lsb"], seed=7)
                c["textures"] = tex
            out.append(c)
        return out

    noise = f"+-{noise_lsb} LSB texture noise"
    variants = {"baseline": base, f"+{jitter_deg:g} deg": with_(angle_offset_deg=jitter_deg),
                f"-{jitter_deg:g} deg": with_(angle_offset_deg=-jitter_deg), noise: with_(noise_lsb=noise_lsb)}
    scores: dict[str, dict[str, float]] = {}
    with _pool(a, assets, base) as pool:  # one warm worker: each variant is a task option, its grader built once
        for name, cases in variants.items():
            over = json.dumps({"cases": cases})
            scores[name] = {f: pool.grade(d, overrides=over).result.score for f, d in subs.items()}
    moved = {f: 0.0 for f in files}  # the pose-free grade's own change under the noise
    if spin:
        g0 = spin_gold(a, case_matrix(a, subs, spin, assets))
        gn = spin_gold(a, case_matrix(a, subs, spin, assets, noise_lsb=noise_lsb))
        moved = {f: gn[f] - g0[f] for f in files}
    rows = []
    for f in files:
        changes = {k: scores[k][f] - scores["baseline"][f] for k in variants if k != "baseline"}
        deltas = {k: abs(v) for k, v in changes.items()}
        excess = {k: abs(v - (moved[f] if k == noise else 0.0)) for k, v in changes.items()}
        worst = max(deltas, key=deltas.get)
        worst_excess = max(excess, key=excess.get)
        rows.append({"file": f, "baseline": scores["baseline"][f], "max_delta": deltas[worst], "worst": worst,
                     "deltas": deltas, "gold_moved": moved[f], "max_excess": excess[worst_excess],
                     "worst_excess": worst_excess})
    return rows


def finite_and_meaningful(r: Result) -> bool:
    return r.status == Status.graded and math.isfinite(r.score) and 0.0 <= r.score <= r.max_score
