"""Rewrites of ggsample09's known mistakes that are not the calibration files: different code,
the same visible mistake. Each is a list of (old, new) replacements on reference.frag.
tests/engine/test_findings.py checks the finding each gets; ``python -m tests.mistake_rewrites [ASSETS]``
prints the table of docs/FEEDBACK.md (every rewrite and calibration shader, both asset sets), and
``python -m tests.mistake_rewrites --margins [ASSETS]`` how far the evidence clears the naming test."""

from __future__ import annotations

import numpy as np

NN = "  vec3 nn = normalize(texture(normal, tc).xyz * 2.0 - 1.0);"
NL = "  vec3 nl = normalize(l);"
NH = "  vec3 nh = normalize(h);"
AMB = "  vec4 iamb = kamb * lamb;"
DIFF = "  vec4 idiff = max(dot(nn, nl), 0.0) * kdiff * ldiff;"
SPEC = "  vec4 ispec = pow(max(dot(nn, nh), 0.0), kshi) * kspec * lspec;"
FC = "  fc = texture(color, tc) * (iamb + idiff) + step(texture(normal, tc).w, 0.0) * ispec;"
OUT = "out vec4 fc;"

# mistake id -> [(rewrite name, [(old, new), ...]), ...]
REWRITES: dict[str, list[tuple[str, list[tuple[str, str]]]]] = {
    "starter": [
        ("flat-constant", [(NN, "  vec3 nn = vec3(0.0, 0.0, 1.0);")]),
        ("flat-cross", [(NN, "  vec3 nn = normalize(cross(vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0)));")]),
    ],
    "no_remap": [
        ("rgb", [(NN, "  vec3 nn = normalize(texture(normal, tc).rgb);")]),
        ("two-steps", [(NN, "  vec3 nn = texture(normal, tc).xyz;\n  nn = normalize(nn);")]),
    ],
    "no_spec_gating": [
        ("added-after", [(FC, "  fc = texture(color, tc) * (iamb + idiff);\n  fc += ispec;")]),
        ("gate-always-open", [(FC, FC.replace("step(texture(normal, tc).w, 0.0)", "step(texture(normal, tc).w, 1.0)"))]),
    ],
    "diffuse_only_bump": [
        ("nh-z", [(SPEC, "  vec4 ispec = pow(max(nh.z, 0.0), kshi) * kspec * lspec;")]),
        ("geometric-normal", [(SPEC, "  const vec3 ng = vec3(0.0, 0.0, 1.0);\n"
                                     "  vec4 ispec = pow(max(dot(ng, nh), 0.0), kshi) * kspec * lspec;")]),
    ],
    "flipped_y": [
        ("negate-after", [(NN, NN + "\n  nn.y = -nn.y;")]),
        ("scale-vector", [(NN, "  vec3 nn = normalize((texture(normal, tc).xyz * 2.0 - 1.0) * vec3(1.0, -1.0, 1.0));")]),
    ],
    "no_specular": [
        ("dropped", [(FC, "  fc = texture(color, tc) * (iamb + idiff);")]),
        ("zero", [(SPEC, "  vec4 ispec = vec4(0.0);")]),
    ],
    "untextured": [
        ("scalar-grey", [(FC, "  fc = (iamb + idiff) * 0.6 + step(texture(normal, tc).w, 0.0) * ispec;")]),
        ("named-base", [(FC, "  vec4 base = vec4(vec3(0.6), 0.6);\n"
                             "  fc = base * (iamb + idiff) + step(texture(normal, tc).w, 0.0) * ispec;")]),
    ],
    "flipped_x": [
        ("negate-after", [(NN, NN + "\n  nn.x = -nn.x;")]),
        ("scale-vector", [(NN, "  vec3 nn = normalize((texture(normal, tc).xyz * 2.0 - 1.0) * vec3(-1.0, 1.0, 1.0));")]),
    ],
    "swapped_xy": [
        ("swizzle-after", [(NN, NN + "\n  nn = nn.yxz;")]),
        ("swizzle-fetch", [(NN, "  vec3 nn = normalize(texture(normal, tc).yxz * 2.0 - 1.0);")]),
    ],
    "fixed_light": [
        ("course-numbers", [(NL, "  vec3 nl = normalize(vec3(4.0, 5.0, 6.0));")]),
        ("constant", [(NL, "  const vec3 L = vec3(0.4, 0.5, 0.6);\n  vec3 nl = L / length(L);")]),
    ],
    "no_ambient": [
        ("zero", [(AMB, "  vec4 iamb = vec4(0.0);")]),
        ("dropped", [(FC, "  fc = texture(color, tc) * idiff + step(texture(normal, tc).w, 0.0) * ispec;")]),
    ],
    "wrong_texcoord": [
        ("sum", [(NN, "  vec2 tn = tc + tc;\n  vec3 nn = normalize(texture(normal, tn).xyz * 2.0 - 1.0);")]),
        ("scaled-first", [(NN, "  vec3 nn = normalize(texture(normal, 2.0 * tc).xyz * 2.0 - 1.0);")]),
    ],
    "swapped_light_half": [
        ("in-the-terms", [(DIFF, "  vec4 idiff = max(dot(nn, nh), 0.0) * kdiff * ldiff;"),
                          (SPEC, "  vec4 ispec = pow(max(dot(nn, nl), 0.0), kshi) * kspec * lspec;")]),
        ("inline", [(DIFF, "  vec4 idiff = max(dot(nn, normalize(h)), 0.0) * kdiff * ldiff;"),
                    (SPEC, "  vec4 ispec = pow(max(dot(nn, normalize(l)), 0.0), kshi) * kspec * lspec;")]),
    ],
    "color_as_normal": [
        ("rgb", [(NN, "  vec3 nn = normalize(texture(color, tc).rgb * 2.0 - 1.0);")]),
        ("named", [(NN, "  vec4 c = texture(color, tc);\n  vec3 nn = normalize(2.0 * c.xyz - 1.0);")]),
    ],
    "normal_as_color": [
        ("rgb-opaque", [(FC, "  fc = vec4(texture(normal, tc).rgb, 1.0);")]),
        ("decoded-normal", [(FC, "  fc = vec4(nn * 0.5 + 0.5, 1.0);")]),
    ],
    "changed_material": [
        ("vec3-constants", [("const vec4 kdiff  = vec4(0.6, 0.6, 0.6, 1.0);", "const vec4 kdiff  = vec4(vec3(0.9), 1.0);"),
                            ("const float kshi  = 40.0;", "const float kshi  = 10.0;")]),
        ("inline-numbers", [(DIFF, "  vec4 idiff = max(dot(nn, nl), 0.0) * vec4(0.9, 0.9, 0.9, 1.0) * ldiff;"),
                            (SPEC, "  vec4 ispec = pow(max(dot(nn, nh), 0.0), 10.0) * kspec * lspec;")]),
    ],
    "normal_to_eye_space": [
        ("mat3", [(OUT, "uniform mat4 mg;\n" + OUT), (NN, NN + "\n  nn = normalize(mat3(mg) * nn);")]),
        ("row-vector", [(OUT, "uniform mat4 mg;\n" + OUT),
                        (NN, NN + "\n  nn = normalize((vec4(nn, 0.0) * transpose(mg)).xyz);")]),
    ],
    "unlit_color": [
        ("opaque", [(FC, "  fc = vec4(texture(color, tc).rgb, 1.0);")]),
        ("named", [(FC, "  vec4 albedo = texture(color, tc);\n  fc = albedo;")]),
    ],
}


def source(reference: str, edits: list[tuple[str, str]]) -> str:
    for old, new in edits:
        assert old in reference, old
        reference = reference.replace(old, new, 1)
    return reference


def rewrites(reference: str):
    """(mistake id, rewrite name, source) for every rewrite."""
    for mid, items in REWRITES.items():
        for name, edits in items:
            yield mid, name, source(reference, edits)


def _table() -> None:  # pragma: no cover - the docs' table
    import sys
    from collections import Counter

    from grader.engine import assets, findings, grading, intake
    from grader.engine import assignment as assignment_mod

    a = assignment_mod.load("ggsample09")
    ref = a.read("reference.frag")
    rows = [(m, f"calibration {b.file}", (a.folder / "calibration" / b.file).read_bytes())
            for b in a.calibration.shaders
            for m in [(findings.mistake_id(b.file.split("/")[-1][:-5]) if b.file.startswith("bad/") else "(none)")]]
    rows += [(m, n, t.encode()) for m, n, t in rewrites(ref)]
    folders = [None] + sys.argv[1:]
    confusion: Counter = Counter()
    for folder in folders:
        g = grading.Grader(a, assets.resolve(folder))
        for mid, name, text in rows:
            r = g.grade(intake.decode(text)).result
            got = next((f.mistake for f in r.findings if f.kind == "known_mistake"), None) or "(none)"
            others = " ".join(f.tag for f in r.findings if f.kind != "known_mistake")
            confusion[(mid, got)] += 1
            print(f"| {folder or 'builtin'} | {mid} | {name} | {r.score:.1f} | {got} | {others} |")
        g.close()
    print()
    for (want, got), n in sorted(confusion.items()):
        print(f"| {want} | {got} | {n} |")


def _margins() -> None:  # pragma: no cover - the docs' margin table
    """For every calibration mistake and rewrite, every case where the mistake's render differs
    from the reference's: how far the render's low-res SSIM to the mistake clears the naming
    test (``min(ssim - MATCH_SSIM, ssim - ssim_to_reference - CLOSER_BY)``), by case size."""
    import sys
    from collections import defaultdict

    from grader.engine import assets, grading, intake
    from grader.engine import assignment as assignment_mod
    from grader.engine import findings as F

    a = assignment_mod.load("ggsample09")
    size = {c.name: c.scale for c in a.spec.cases}
    rows = [(F.mistake_id(b.file.split("/")[-1][:-5]), (a.folder / "calibration" / b.file).read_bytes())
            for b in a.calibration.shaders if b.file.startswith("bad/")]
    rows += [(m, t.encode()) for m, _n, t in rewrites(a.read("reference.frag"))]
    seen: dict = {}
    match = F.match

    def recording(students, sides, names):
        for s, side, name in zip(students, sides, names):
            mid = seen["want"]
            if s is not None and side.idx.size and side.informative.get(mid):
                st = F.Student.of(s, side.idx)
                sm = side.mistakes[mid].ssim(st)
                seen["cases"].append((name, min(sm - F.MATCH_SSIM, sm - side.reference.ssim(st) - F.CLOSER_BY)))
        return match(students, sides, names)

    F.match = recording  # grader.engine.finder calls it through the module
    margins: dict = defaultdict(list)
    for folder in [None] + sys.argv[2:]:
        g = grading.Grader(a, assets.resolve(folder))
        for mid, text in rows:
            seen.update(want=mid, cases=[])
            r = g.grade(intake.decode(text)).result
            if any(f.mistake == mid for f in r.findings):
                for name, m in seen["cases"]:
                    margins[(folder or "builtin", size[name])].append(m)
        g.close()
    for (kind, scale), ms in sorted(margins.items()):
        ms = np.array(ms)
        print(f"| {kind} | {scale:g} | {ms.size} | {(ms >= 0).sum()} | {ms.min():.4f} | {np.median(ms):.4f} |")


if __name__ == "__main__":  # pragma: no cover
    import sys

    _margins() if sys.argv[1:2] == ["--margins"] else _table()
