"""Findings for one warm :class:`~grader.engine.grading.Grader`, drawn with its renderer: the
reference side they compare against (each known mistake's render of every case and the
reference under a moved light, cached with the references), what a linked program reads and
declares, and the findings of a graded submission's frames. The comparisons themselves are
:mod:`grader.engine.findings`'s pure functions; this module owns the draws and their order.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import moderngl
import numpy as np

from grader.engine import assets as assets_mod
from grader.engine import findings as findings_mod
from grader.engine import intake, measure
from grader.engine.assignment import Assignment, Case
from grader.engine.render import BuildError, Renderer
from grader.engine.result import CaseResult

Region = tuple[slice, slice]


@dataclass
class Watched:
    """One case as the findings see it: the reference side of the comparisons, and the case
    with only the light moved (None: the spec moves no light)."""

    case: Case
    region: Region
    side: findings_mod.CaseSide
    probe: Case | None


class Finder:
    """The findings side of a warm grader for one assignment, renderer and vertex sources."""

    def __init__(self, assignment: Assignment, renderer: Renderer, vertex: dict[str, str]):
        self.assignment = assignment
        self.spec = assignment.spec
        self.renderer = renderer
        self.vertex = vertex  # case name -> its vertex source (the key of a program)
        self.mistakes = self._mistakes()
        self.cases: list[Watched] = []  # in case order, set by :meth:`watch` once the references are loaded
        self._facts: tuple[set[str], set[str]] | None = None  # what the reference reads (samplers, inputs)
        # seconds the last grade spent on findings (``grader bench``): matching the known
        # mistakes, reading the linked program, the unlit probe's extra draws
        self.timings = {"match": 0.0, "program": 0.0, "probe": 0.0, "measure": 0.0}
        # the measurement (grader/engine/measure.py): the reference's fit and each known mistake's
        # tags, set by :meth:`watch_measure`; None where the spec has no [probe]
        self.measured_reference: measure.Measured | None = None
        self.mistake_tags: dict[str, frozenset[str]] = {}
        self._maps: measure.Textures | None = None

    # --- the reference side --------------------------------------------------------------------

    def _mistakes(self) -> dict[str, findings_mod.Mistake]:
        """Every known-bad calibration shader, by id (its file's stem without ``bNN_``)."""
        out = {}
        for band in self.assignment.calibration.shaders:
            path = self.assignment.folder / "calibration" / band.file
            if band.file.startswith("bad/") and path.is_file():
                mid = findings_mod.mistake_id(Path(band.file).stem)
                out[mid] = findings_mod.Mistake(mid, band.hint or band.why, band.hint_ja, band.unlit)
        return out

    def probe_case(self, case: Case) -> Case | None:
        """``case`` with only the light moved: every vector-valued case uniform (a direction,
        as the specs use them) set to the first other case's value, or back to its initializer
        where ``case`` sets it. None when no case moves one."""
        moved: dict = {}
        for c in self.spec.cases:
            for name, value in c.uniforms.items():
                if isinstance(value, list):
                    moved.setdefault(name, value)
        if not moved:
            return None
        uniforms = dict(case.uniforms)
        for name, value in moved.items():
            if name in uniforms:
                del uniforms[name]
            else:
                uniforms[name] = value
        return case.model_copy(update={"uniforms": uniforms})

    def render_extras(self, arrays: dict[str, np.ndarray], region_of: Callable[[np.ndarray, float], Region]
                      ) -> dict[str, np.ndarray]:
        """Each known mistake's render of every case, and the reference's under the probe light,
        as the comparison's low-res luma of the case's crop (:func:`findings.small`), keyed as
        the reference cache keeps them. ``region_of(geometry, scale)`` is the grader's crop."""
        out = {}
        jobs = [(f"mistake/{m}", (self.assignment.folder / "calibration" / b.file).read_text(encoding="utf-8"), False)
                for b in self.assignment.calibration.shaders
                if (m := findings_mod.mistake_id(Path(b.file).stem)) in self.mistakes and b.file.startswith("bad/")]
        jobs.append(("probe", self.assignment.read(self.spec.shaders.reference), True))
        out.update(self._measure_extras(jobs))
        for key, text, probe in jobs:
            try:
                with ExitStack() as stack:
                    programs: dict[str, moderngl.Program] = {}
                    for case in self.spec.cases:
                        drawn = self.probe_case(case) if probe else case
                        if drawn is None:
                            continue
                        vs = self.vertex[case.name]
                        if vs not in programs:
                            programs[vs] = stack.enter_context(self.renderer.program(text, vs))
                        region = region_of(arrays[f"{case.name}/geometry"], case.scale)
                        frame = self.renderer.draw(programs[vs], drawn, region=region)
                        out[f"{case.name}/{key}/small"] = findings_mod.small_luma(frame.to_8bit())
            except BuildError:  # a calibration shader that no longer builds is no known mistake
                continue
        return out

    # --- the measurement (grader/engine/measure.py) ------------------------------------------------

    @property
    def measures(self) -> bool:
        """Whether this assignment and renderer measure: a ``[probe]`` and no multisampling."""
        return self.spec.probe is not None and self.renderer.samples == 0

    def _measure_extras(self, jobs: list[tuple[str, str, bool]]) -> dict[str, np.ndarray]:
        """The reference's measurement draws (``measure/reference``) and each known mistake's
        measured tags (``measure/mistake/<id>``), for the reference cache."""
        if not self.measures:
            return {}
        reference = self.assignment.read(self.spec.shaders.reference)
        with self.renderer.program(reference, self.assignment.vertex_source()) as program:
            samples = self.samples(program, depth=True)
        out = {"measure/reference": np.stack(samples)}
        self.watch_measure(out)
        for key, text, probe in jobs:
            if probe:
                continue
            try:
                with self.renderer.program(text, self.assignment.vertex_source()) as program:
                    tags = sorted(f.tag for f in self.measured(program, depth=True))
            except BuildError:
                continue
            out[f"measure/{key}"] = np.array(tags or [""], dtype=str)
        return out

    def samples(self, program: moderngl.Program, depth: bool) -> list[np.ndarray]:
        """``program``'s measurement draws, each at its texel centres."""
        return [measure.texel_samples(self.renderer.draw_square(program, d.case, d.matrices, measure.SIDE, depth).raw)
                for d in measure.probe_draws(self.spec)]

    def _fit(self, samples: list[np.ndarray]) -> measure.Measured:
        assert self.spec.probe is not None
        tex = self.assignment.texture(self.spec.probe.normal)
        return measure.fit(samples, measure.encoded_map(tex), tex.kind == "gradient_from_height")

    def watch_measure(self, arrays: dict[str, np.ndarray]) -> None:
        """Keep the reference's fit and the known mistakes' tags from the reference arrays."""
        p = self.spec.probe
        if not self.measures or p is None or "measure/reference" not in arrays:
            return
        self.measured_reference = self._fit(list(arrays["measure/reference"]))
        mask = self.assignment.texture(p.region or p.normal)
        color = self.assignment.texture(p.color) if p.color else None
        alpha = (lambda t: assets_mod.texture_pixels(self.renderer.asset_set, t)[..., 3])  # noqa: E731
        self._maps = measure.Textures(alpha(mask), alpha(color) if color else None, mask, color)
        self.mistake_tags = {key.split("/", 2)[2]: frozenset(str(t) for t in arrays[key] if t)
                             for key in arrays if key.startswith("measure/mistake/")}

    def measured(self, program: moderngl.Program, depth: bool) -> list[findings_mod.Finding]:
        """What ``program`` computes that the reference does not (measured findings); ``depth``:
        the graded draws used the depth buffer (the measurement draws in their state)."""
        if self.measured_reference is None or self._maps is None:
            return []
        t0 = time.perf_counter()
        try:
            student = self._fit(self.samples(program, depth))
        except moderngl.Error:
            return []
        finally:
            self.timings["measure"] = time.perf_counter() - t0
        assert self.spec.probe is not None
        return measure.differences(student, self.measured_reference, self._maps,
                                   self.assignment.texture(self.spec.probe.normal))

    def watch(self, cases: list[tuple[Case, Region, dict[str, np.ndarray]]]) -> None:
        """Keep each case's reference side, in case order, from its region and its reference
        arrays (``ref/rgb``, ``ref/cov`` and the extras, keyed without the case's name)."""
        self.cases = []
        for case, region, arrays in cases:
            side = findings_mod.CaseSide.of(
                findings_mod.small_luma(arrays["ref/rgb"][region]), findings_mod.small_mask(arrays["ref/cov"][region]),
                {m: arrays[f"mistake/{m}/small"] for m in self.mistakes if f"mistake/{m}/small" in arrays},
                arrays.get("probe/small"))
            self.cases.append(Watched(case, region, side, self.probe_case(case)))

    # --- what the program reads --------------------------------------------------------------

    def _reads(self, fragment: str, program: moderngl.Program) -> tuple[set[str], set[str] | None]:
        """The samplers ``program`` samples and the vertex outputs ``fragment`` reads (None
        when the probe program does not build)."""
        samplers = {t.sampler for t in self.spec.textures if t.sampler in set(program)}
        probe = findings_mod.probe_vertex(self.assignment.vertex_source())
        if probe is None:
            return samplers, None
        try:
            with self.renderer.program(fragment, probe) as prog:
                return samplers, findings_mod.read_inputs(prog)
        except BuildError:
            return samplers, None

    def _reference_reads(self) -> tuple[set[str], set[str]]:
        if self._facts is None:
            text = self.assignment.read(self.spec.shaders.reference)
            with self.renderer.program(text, self.assignment.vertex_source()) as prog:
                samplers, inputs = self._reads(text, prog)
            self._facts = (samplers, inputs or set())
        return self._facts

    def program_findings(self, src: intake.Source, program: moderngl.Program,
                         below_full: bool = True) -> list[findings_mod.Finding]:
        """Uniforms the program declares that the course program never sets (and that have no
        initializer), always: a sampler named as the slide names it reads unit 0 and may earn
        full marks here by that chance alone, and the student should hear why. Below full marks
        also the inputs the reference reads and this program never does."""
        every = [c.name for c in self.spec.cases if c.visible]
        hidden = len(self.spec.cases) - len(every)
        if not below_full:
            return self._unset_uniforms(program, every, hidden)
        t0 = time.perf_counter()
        ref_samplers, ref_inputs = self._reference_reads()
        samplers, inputs = self._reads(src.compile_text, program)
        out = []
        for tex in self.spec.textures:
            if tex.sampler in ref_samplers and tex.sampler not in samplers:
                out.append(findings_mod.finding("unread_input", findings_mod.unread_texture_text(tex.kind),
                                                {"name": tex.sampler}, cases=every, hidden=hidden))
        for name in sorted(ref_inputs - (inputs if inputs is not None else ref_inputs)):
            out.append(findings_mod.finding("unread_input", findings_mod.UNREAD_INPUT, {"name": name},
                                            cases=every, hidden=hidden))
        out += self._unset_uniforms(program, every, hidden)
        self.timings["program"] = time.perf_counter() - t0
        return out

    def _unset_uniforms(self, program: moderngl.Program, every: list[str], hidden: int) -> list[findings_mod.Finding]:
        known = set(self.spec.uniforms) | {t.sampler for t in self.spec.textures}
        known |= {n for c in self.spec.cases for n in c.uniforms}
        for vs in set(self.vertex.values()):
            known |= findings_mod.declared_uniforms(vs)
        unit0 = next((t.sampler for t in self.spec.textures if t.unit == 0), None)
        out = []
        for name in sorted(set(program)):
            member = program[name]
            if name in known or name.startswith("gl_") or not isinstance(member, moderngl.Uniform):
                continue
            if any(member.read()):  # an initializer gave it a value
                continue
            if findings_mod.is_sampler(member):
                key, params = ((findings_mod.UNSET_SAMPLER, {"name": name, "texture": unit0}) if unit0 else
                               (findings_mod.UNSET_SAMPLER_EMPTY, {"name": name}))
            else:
                key, params = findings_mod.UNSET_VALUE, {"name": name}
            out.append(findings_mod.finding("unset_uniform", key, params, cases=every, hidden=hidden))
        return out

    # --- what the frames show ------------------------------------------------------------------

    def unlit(self, programs: dict[str, moderngl.Program], crops: list[np.ndarray]) -> bool | None:
        """Whether the renders stay put when only the light moves: each case drawn again with
        its probe's uniforms, until one moves (a lit shader stops after one or two draws; a
        shader with a fixed light moves where its highlight does). None without a probe."""
        t0 = time.perf_counter()
        try:
            return self._probe(programs, crops)
        finally:
            self.timings["probe"] += time.perf_counter() - t0

    def _probe(self, programs: dict[str, moderngl.Program], crops: list[np.ndarray]) -> bool | None:
        probed = False
        for seen, crop8 in zip(self.cases, crops):
            if seen.probe is None or seen.side.reference_change is None:
                continue
            probed = True
            frame = self.renderer.draw(programs[self.vertex[seen.case.name]], seen.probe, region=seen.region)
            student = findings_mod.small_luma(crop8)
            if findings_mod.light_changed(student, findings_mod.small_luma(frame.to_8bit()), seen.side):
                return False
        return True if probed else None

    def render_findings(self, programs: dict[str, moderngl.Program], cases: list[CaseResult], crops: list[np.ndarray],
                        unlit: bool | None, below_full: bool) -> list[findings_mod.Finding]:
        """Findings from the frames: values out of range, and for a submission below full marks
        the known mistake its renders look like, and whether they ignore the light (``unlit``:
        what :meth:`unlit` said already, None when it was not asked)."""
        visible = {c.name: c.visible for c in cases}
        out = []
        for kind, key, attr in (("nonfinite", findings_mod.NONFINITE, "nonfinite_pixels"),
                                ("out_of_range", findings_mod.OUT_OF_RANGE, "out_of_range_pixels")):
            shown, hidden = findings_mod.split_cases([c.name for c in cases if getattr(c, attr)], visible)
            if shown or hidden:
                out.append(findings_mod.finding(kind, key, cases=shown, hidden=hidden))
        if below_full and self.mistakes:
            t0 = time.perf_counter()
            smalls = [findings_mod.small_luma(c) for c in crops]
            found = findings_mod.match(smalls, [s.side for s in self.cases], [s.case.name for s in self.cases])
            self.timings["match"] = time.perf_counter() - t0
            if found is not None:
                mistake = self.mistakes[found.mistake]
                shown, hidden = findings_mod.split_cases(found.cases, visible)
                out.insert(0, findings_mod.finding("known_mistake", "", mistake=mistake.id, cases=shown, hidden=hidden,
                                                   message=mistake.hint, message_ja=mistake.hint_ja or None))
                if mistake.unlit and unlit is None:
                    unlit = self.unlit(programs, crops)
        if unlit:
            unlit_cases = [s.case.name for s in self.cases if s.probe is not None]
            shown, hidden = findings_mod.split_cases(unlit_cases, visible)
            out.append(findings_mod.finding("unlit", findings_mod.UNLIT, cases=shown, hidden=hidden))
        return out
