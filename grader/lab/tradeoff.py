"""``grader tradeoff``: grading error against run time over the grading configuration.

Each configuration (render scale, MSAA samples, case set, similarity metric) grades the same
submissions, the calibration set and generated student-like variants, on one warm worker; its
error is |score - gold score| per submission, where the gold is the pose-free grade: each condition
of the spec over the whole spin (:mod:`grader.lab.spin`).
"""

from __future__ import annotations

import json
import statistics
import time
from dataclasses import dataclass

from grader.engine import assignment as assignment_mod
from grader.lab import spin
from grader.lab.samples import at_end_of_main
from grader.sandbox import PoolConfig, WorkerPool
from grader.settings import DEFAULT_ASSIGNMENT

EXTRA_POSES = (0.05, 0.1, 0.2, 0.3, 0.35, 0.4)  # 36 to 288 degrees, six distinct angles (t and t + 0.5 are one at 4 pi per cycle)
TIMEOUT_S = 60.0  # CPU seconds per submission: the gold configuration renders 2x with 4x MSAA
MEMORY_MB = 4096  # per worker: rendering the references of the 2x, 4x MSAA row (or the spin gold's 72 cases) outgrows the default 2 GB
ITERATION_TIMEOUT_S = 120.0  # the iteration sweep's largest counts are slow by design
ITERATION_REPEATS = 5  # timed grades per iteration count (after one untimed)


@dataclass(frozen=True)
class Config:
    name: str
    scale: float = 1.0
    samples: int = 0
    cases: str = "default"  # "visible", "default" or "many"
    metric: str = "ssim+low"
    # texture-space cases added to the case set (docs/TRADEOFF.md): the first at the course's
    # light, the second at the light of the first case that moves it; needs the assignment's
    # atlas vertex shader (:func:`atlas_vertex`)
    atlas: int = 0
    atlas_size: tuple[int, int] | None = None  # None: the texture's resolution
    atlas_hidden: bool = False  # also each hidden case (its light and texture overrides) as an atlas case


GOLD = Config("2x, 4x MSAA, default + 6 poses", 2.0, 4, "many")  # the gold before the spin gold, now a row
SWEEP = [
    Config("0.25x", 0.25), Config("0.5x", 0.5), Config("1x (default)", 1.0), Config("2x", 2.0),
    Config("0.5x 4xMSAA", 0.5, 4), Config("1x 2xMSAA", 1.0, 2), Config("1x 4xMSAA", 1.0, 4),
    Config("1x visible cases only", cases="visible"), Config("1x default + 6 poses", cases="many"),
    Config("1x SSIM mean only", metric="ssim"), Config("1x FLIP", metric="flip"), Config("0.5x FLIP", 0.5, metric="flip"),
]
# texture-space ("atlas") cases, for assignments that ship an atlas vertex shader
ATLAS_SWEEP = [
    Config("1x visible + 1 atlas", cases="visible", atlas=1),
    Config("1x visible + 2 atlas (two lights)", cases="visible", atlas=2),
    Config("1x visible + 2 atlas 512x256", cases="visible", atlas=2, atlas_size=(512, 256)),
    Config("1x default + 2 atlas", atlas=2),
    Config("1x visible + hidden cases as atlas", cases="visible", atlas_hidden=True),
    Config("1x visible + hidden as atlas 512x256", cases="visible", atlas_hidden=True, atlas_size=(512, 256)),
]
ATLAS_SUFFIX = "_atlas"  # the atlas variant of the vertex shader: <vertex stem>_atlas.vert beside it


_NN = "  vec3 nn = normalize(texture(normal, tc).xyz * 2.0 - 1.0);"
# Near misses as edits of the lecture's Blinn-Phong template: name -> (line, replacement) pairs,
# every line of which the reference must have for the edit to apply.
TEXT_EDITS = {
    "bump-30%": [(_NN, _NN + "\n  nn = normalize(mix(vec3(0.0, 0.0, 1.0), nn, 0.3));")],
    "bump-60%": [(_NN, _NN + "\n  nn = normalize(mix(vec3(0.0, 0.0, 1.0), nn, 0.6));")],
    "bump-z-half": [(_NN, _NN + "\n  nn = normalize(vec3(nn.xy, nn.z * 0.5));")],
    "shininess-20": [("kshi  = 40.0", "kshi  = 20.0")],
    "shininess-80": [("kshi  = 40.0", "kshi  = 80.0")],
    "diffuse-0.7": [("kdiff  = vec4(0.6, 0.6, 0.6, 1.0)", "kdiff  = vec4(0.7, 0.7, 0.7, 1.0)")],
    "light-bent": [("vec3 nl = normalize(l);", "vec3 nl = normalize(l + vec3(0.2, 0.0, 0.0));")],
    "unnormalized-l-h": [("vec3 nl = normalize(l);", "vec3 nl = l;"), ("vec3 nh = normalize(h);", "vec3 nh = h;")],
}
# Near misses of the output itself, added at the end of main ({out}: the fragment output), for a
# reference that has none of the template's lines.
OUTPUT_EDITS = {
    "darker-10%": "  {out}.rgb *= 0.9;\n",
    "gamma-1.2": "  {out}.rgb = pow(max({out}.rgb, vec3(0.0)), vec3(1.2));\n",
    "desaturated-30%": "  {out}.rgb = mix({out}.rgb, vec3(dot({out}.rgb, vec3(0.2126, 0.7152, 0.0722))), 0.3);\n",
    "red-tint": "  {out}.r += 0.05;\n",
}


def near_misses(ref: str, output: str = "fc") -> dict[str, str]:
    """Student-like near misses of the reference text ``ref``: each of :data:`TEXT_EDITS` whose
    lines it has, and :data:`OUTPUT_EDITS` on the fragment output ``output`` as well where fewer
    than four apply (a reference that shares little of the lecture's template, such as dot3's)."""
    edits = {}
    for name, pairs in TEXT_EDITS.items():
        if all(old in ref for old, _ in pairs):
            text = ref
            for old, new in pairs:
                text = text.replace(old, new)
            edits[name] = text
    if len(edits) < 4:
        edits.update({name: at_end_of_main(ref, line.format(out=output)) for name, line in OUTPUT_EDITS.items()})
    return edits


def variants(a: assignment_mod.Assignment) -> dict[str, bytes]:
    """Student-like near misses and partial work, generated from the reference."""
    ref = (a.folder / a.spec.shaders.reference).read_text()
    return {k: v.encode() for k, v in near_misses(ref, a.spec.render.fragment_output).items()}


def submissions(a: assignment_mod.Assignment) -> dict[str, bytes]:
    subs = {b.file: (a.folder / "calibration" / b.file).read_bytes() for b in a.calibration.shaders}
    subs.update(variants(a))
    return subs


def atlas_vertex(a: assignment_mod.Assignment) -> str | None:
    """The assignment's atlas vertex shader (relative to its folder), or None without one."""
    vertex = a.folder / a.spec.shaders.vertex
    path = vertex.with_name(vertex.stem + ATLAS_SUFFIX + vertex.suffix)
    return str(path.relative_to(a.folder)) if path.is_file() else None


def atlas_cases(a: assignment_mod.Assignment, n: int, size: tuple[int, int] | None = None) -> list[dict]:
    """``n`` texture-space cases at the first case's pose: the course's light, then the light of
    the first case that moves one (every vector-valued case uniform it sets)."""
    vertex = atlas_vertex(a)
    if vertex is None:
        raise ValueError(f"{a.name}: no atlas vertex shader beside {a.spec.shaders.vertex}")
    moved = next(({k: v for k, v in c.uniforms.items() if isinstance(v, list)} for c in a.spec.cases
                  if any(isinstance(v, list) for v in c.uniforms.values())), {})
    lights = [{}, moved][:n]
    out = []
    for i, uniforms in enumerate(lights):
        first = a.spec.cases[0]
        case = {"name": f"atlas-{i + 1}", "t": first.t, "angle_offset_deg": first.angle_offset_deg, "visible": False,
                "kind": "atlas", "vertex": vertex}
        if uniforms:
            case["uniforms"] = uniforms
        if size:
            case["size"] = list(size)
        out.append(case)
    return out


def _overrides(a: assignment_mod.Assignment, cfg: Config) -> dict:
    cases = [c.model_dump(exclude_defaults=True) for c in a.spec.cases]
    if cfg.cases == "visible":
        cases = [c for c, full in zip(cases, a.spec.cases) if full.visible]
    elif cfg.cases == "many":
        # extra poses of the first case's condition, which keeps its share of the grade
        first = spin.conditions(a)[0]
        w = first.weight / (first.count + len(EXTRA_POSES))
        cases = [dict(c, weight=w) if full in first.cases else c for c, full in zip(cases, a.spec.cases)]
        cases += [dict(first.base, name=f"extra-{t:g}", t=t, visible=True, weight=w) for t in EXTRA_POSES]
    if cfg.atlas:
        cases += atlas_cases(a, cfg.atlas, cfg.atlas_size)
    if cfg.atlas_hidden:  # one atlas case per condition that only hidden cases have (its first case's pose)
        firsts = [cond.cases[0] for cond in spin.conditions(a) if not any(c.visible for c in cond.cases)]
        cases += [dict(c.model_dump(exclude_defaults=True, exclude={"scale"}), name=f"{c.name}-atlas", kind="atlas",
                       vertex=atlas_vertex(a), **({"size": list(cfg.atlas_size)} if cfg.atlas_size else {}))
                  for c in firsts]
    scoring = {"metric": cfg.metric}
    if cfg.scale != 1.0:  # the SSIM window and the high-pass cover the same part of the object at every size
        scoring.update(spin.scoring_scaled(a, cfg.scale))
    return {"cases": cases, "scoring": scoring}


def measure(a: assignment_mod.Assignment, cfg: Config, subs: dict[str, bytes], assets: str | None) -> dict:
    w, h = a.spec.render.size
    size = (max(int(w * cfg.scale), 16), max(int(h * cfg.scale), 16))
    pool_cfg = PoolConfig(assignment=a.loaded_as, assets=assets, workers=1, size=size, samples=cfg.samples,
                          overrides=json.dumps(_overrides(a, cfg)), timeout_s=TIMEOUT_S, memory_mb=MEMORY_MB)
    with WorkerPool(pool_cfg) as pool:
        pool.grade(next(iter(subs.values())))
        scores, times = {}, []
        for name, data in subs.items():
            t0 = time.perf_counter()
            scores[name] = pool.grade(data).result.score
            times.append(time.perf_counter() - t0)
    return {"scores": scores, "median_ms": statistics.median(times) * 1000}


SPIN_ANGLES = 24  # the spin gold's angles per condition (docs/TRADEOFF.md: 12 at 2x agrees to 0.13 points)
SPIN_GOLD = "gold: each condition over the whole spin (24 angles)"


def run(assignment: str = DEFAULT_ASSIGNMENT, assets: str | None = None, configs=None, echo=print,
        gold_config: Config | None = None) -> list[dict]:
    """Grade :func:`submissions` under each of ``configs`` (default :data:`SWEEP`, the old gold
    configuration :data:`GOLD` among them, and :data:`ATLAS_SWEEP` for an assignment with an atlas
    vertex shader): a row per configuration with its median time and its error against the gold.
    The gold is the spin gold (:func:`grader.lab.spin.spin_gold`: every condition of the spec
    over the whole spin, pose-free), or the grades under ``gold_config`` where one is given."""
    a = assignment_mod.load(assignment)
    subs = submissions(a)
    if configs is None:
        configs = [GOLD] + SWEEP + (ATLAS_SWEEP if atlas_vertex(a) else [])
    if gold_config is None:
        t0 = time.perf_counter()
        gold = {"scores": spin.spin_gold(a, spin.case_matrix(a, subs, SPIN_ANGLES, assets)),
                "median_ms": (time.perf_counter() - t0) / len(subs) * 1000}
        name = SPIN_GOLD
    else:
        gold, name = measure(a, gold_config, subs, assets), gold_config.name
    rows = [{"config": name, "median_ms": gold["median_ms"], "mean_err": 0.0, "max_err": 0.0, "worst": ""}]
    for cfg in configs:
        m = measure(a, cfg, subs, assets)
        errs = {k: abs(m["scores"][k] - gold["scores"][k]) for k in subs}
        worst = max(errs, key=errs.get)
        rows.append({"config": cfg.name, "median_ms": m["median_ms"], "mean_err": statistics.mean(errs.values()),
                     "max_err": errs[worst], "worst": worst})
        echo(f"  {cfg.name:28s} {m['median_ms']:8.1f} ms  mean |d| {rows[-1]['mean_err']:5.2f}  max |d| {errs[worst]:5.2f} ({worst})")
    front = pareto(rows[1:])
    for r in rows:
        r["pareto"] = r["config"] in front
    return rows


def pareto(rows: list[dict]) -> set[str]:
    """Configurations no other one beats on both time and mean error."""
    out = set()
    for r in rows:
        if not any(o is not r and o["median_ms"] <= r["median_ms"] and o["mean_err"] <= r["mean_err"]
                   and (o["median_ms"] < r["median_ms"] or o["mean_err"] < r["mean_err"]) for o in rows):
            out.add(r["config"])
    return out


def _labels(ax, pts: list[dict], dpi: float, size: int = 8) -> None:
    """Name every point, each label raised in steps of one line until it overlaps no label
    already placed (configurations of nearly equal time and error, e.g. the MSAA rows, would
    otherwise print on top of each other). Sizes are estimated in display pixels from the font
    size; a label's box is its text's width at about 0.55 em per character."""
    em = size * dpi / 72
    right = ax.get_window_extent().x1
    placed: list[tuple[float, float, float, float]] = []
    for r in sorted(pts, key=lambda r: (r["mean_err"], r["median_ms"])):
        x, y = ax.transData.transform((r["median_ms"], r["mean_err"]))
        w, h = 0.55 * em * len(r["config"]), 1.1 * em
        dx = 5.0 if x + 5 * dpi / 72 + w <= right else -5.0  # a label that would leave the axes goes left
        dy = 4.0
        while True:
            box = (x + 5 * dpi / 72 if dx > 0 else x - 5 * dpi / 72 - w, y + dy * dpi / 72, w, h)
            if not any(box[0] < b[0] + b[2] and b[0] < box[0] + box[2] and box[1] < b[1] + b[3] and b[1] < box[1] + box[3]
                       for b in placed):
                break
            dy += 1.2 * size  # a line plus a gap, so stacked boxes do not touch
        placed.append(box)
        ax.annotate(r["config"], (r["median_ms"], r["mean_err"]), textcoords="offset points", xytext=(dx, dy),
                    fontsize=size, ha="left" if dx > 0 else "right", arrowprops=dict(arrowstyle="-", lw=0.4, color="#888") if dy > 4 else None)


def plot(rows: list[dict], path, assignment: str = DEFAULT_ASSIGNMENT) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5), dpi=120)
    pts = rows[1:]  # the first row is the gold configuration
    for r in pts:
        ax.scatter(r["median_ms"], r["mean_err"], color="#c62828" if r["pareto"] else "#5b6ee1", zorder=3)
    ax.set_xscale("log")
    front = sorted((r for r in pts if r["pareto"]), key=lambda r: r["median_ms"])
    ax.plot([r["median_ms"] for r in front], [r["mean_err"] for r in front], color="#c62828", lw=1, label="Pareto front")
    ax.set_xlabel("median time per submission, ms (one warm worker, log scale)")
    ax.set_ylabel("mean |score - gold score|, points of 100")
    ax.set_title(f"Grading error against run time ({assignment}, llvmpipe)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()  # before the labels, which are placed in the final axes' pixels
    ax.autoscale_view()
    _labels(ax, pts, fig.dpi)
    fig.savefig(path)


def iteration_sweep(a: assignment_mod.Assignment, assets: str | None = None, echo=print) -> list[dict]:
    """The reference's own cost against accuracy over its iteration count (``[iteration]`` in the
    spec): the reference with N iterations graded against the reference with the gold count."""
    import re

    it = a.spec.iteration
    if it is None:
        return []
    ref = (a.folder / a.spec.shaders.reference).read_text()
    decl = re.compile(rf"uniform\s+int\s+{re.escape(it.uniform)}\s*=\s*\d+\s*;")
    if not decl.search(ref):
        raise ValueError(f"{a.name}: the reference declares no 'uniform int {it.uniform} = N;'")
    cases = [dict(c.model_dump(exclude_defaults=True), uniforms={**c.uniforms, it.uniform: it.gold}) for c in a.spec.cases]
    pool_cfg = PoolConfig(assignment=a.loaded_as, assets=assets, workers=1, timeout_s=ITERATION_TIMEOUT_S,
                          overrides=json.dumps({"cases": cases}))
    rows = []
    with WorkerPool(pool_cfg) as pool:
        for n in [*it.values, it.gold]:
            src = decl.sub(f"const int {it.uniform} = {n};", ref).encode()  # the case uniform cannot reach a const
            pool.grade(src)
            times, result = [], None
            for _ in range(ITERATION_REPEATS):
                t0 = time.perf_counter()
                result = pool.grade(src).result
                times.append(time.perf_counter() - t0)
            row = {"iterations": n, "median_ms": statistics.median(times) * 1000, "score": result.score,
                   "min_ssim": min(c.ssim for c in result.cases if c.ssim is not None)}
            rows.append(row)
            echo(f"  {it.uniform} = {n:4d}: {row['median_ms']:7.1f} ms, score {row['score']:6.2f}, min SSIM {row['min_ssim']:.5f}")
    return rows
