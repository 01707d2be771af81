"""The shaders the lab tools and tests grade: an assignment's calibration set, the hostile
inputs a service sees every week, shaders at the pre-check's limits, never-seen copies (cold
driver cache), and a way to saturate the machine while grading them."""

from __future__ import annotations

import re
import subprocess
import sys
from contextlib import contextmanager
from dataclasses import dataclass

from grader.engine import assignment as assignment_mod
from grader.engine import precheck
from grader.engine.intake import strip_comments
from grader.engine.result import Status


@dataclass
class Sample:
    name: str
    data: bytes
    expect: Status | None = None  # the verdict a hostile sample must get


def calibration_samples(a: assignment_mod.Assignment) -> list[Sample]:
    files = [a.folder / a.spec.shaders.reference] + [a.folder / "calibration" / b.file for b in a.calibration.shaders]
    return [Sample(f.name, f.read_bytes()) for f in files]


_MAIN = re.compile(r"\bvoid\s+main\s*\(\s*(?:void\s*)?\)\s*\{")


def _main_body(text: str) -> tuple[int, int] | None:
    """Where ``void main`` starts and where its closing ``}`` is (braces in comments do not
    count), or None when the text has no main."""
    code = strip_comments(text)  # same length and offsets as ``text``
    m = _MAIN.search(code)
    if m is None:
        return None
    depth = 0
    for i in range(m.end() - 1, len(code)):
        if code[i] == "{":
            depth += 1
        elif code[i] == "}":
            depth -= 1
            if depth == 0:
                return m.start(), i
    return None


def at_end_of_main(text: str, code: str) -> str:
    """``text`` with ``code`` (whole lines) inserted before the ``}`` that closes ``main``
    (the last ``}`` of the file where no main is found)."""
    span = _main_body(text)
    end = span[1] if span else text.rstrip().rfind("}")
    return text[:end] + code + text[end:]


def before_main(text: str, code: str) -> str:
    """``text`` with ``code`` (whole lines) inserted before ``void main``."""
    span = _main_body(text)
    start = span[0] if span else len(text)
    return text[:start] + code + text[start:]


def hostile_samples(a: assignment_mod.Assignment) -> list[Sample]:
    """The kinds of hostile input the service sees every week, built from any assignment's
    reference: code added at the end of ``main`` feeds the fragment output (the spec's
    ``render.fragment_output``), so the driver cannot drop it, and helpers go before ``main``."""
    ref = (a.folder / a.spec.shaders.reference).read_text()
    out = a.spec.render.fragment_output

    def feeding(lines: str, factor: str) -> str:  # a block of its own: its names shadow nothing of main's
        return at_end_of_main(ref, f"  {{\n{lines}  {out} = {factor} * {out};\n  }}\n")

    endless = feeding("    float x = gl_FragCoord.x;\n    while (x >= 0.0) { x += 1.0; if (x > 1e30) x = 0.0; }\n", "x")
    long_loop = feeding("    float x = fract(gl_FragCoord.x * 0.001);\n"
                        "    for (int i = 0; i < 100000000; ++i) x = fract(x * 1.0001 + 0.1);\n", "x")
    nan = feeding("", "sqrt(fract(gl_FragCoord.x / 64.0) - 0.5)")  # NaN in every other 32-pixel stripe
    array = feeding("    float big[100000000];\n    big[int(gl_FragCoord.x)] = 1.0;\n", "big[0]")
    syntax = at_end_of_main(ref, f"  {out} = {out}\n")  # no ';' before main's '}'
    chain = before_main(ref, "float hostile_chain(float x) { return " + " + ".join(["x * 1.0001"] * 3400) + "; }\n")
    fbomb = before_main(ref, "#define D1(x) x x\n" + "".join(f"#define D{k}(x) D{k-1}(D{k-1}(x))\n" for k in range(2, 7))
                        + "float hostile_bomb(float x) { return D6(D6(x)); }\n")
    bomb = "#version 410 core\n" + "".join(f"#define A{i} A{i-1} A{i-1}\n" for i in range(1, 40)).replace("A0 A0", "x x")
    bomb += f"out vec4 {out};\nvoid main() {{ float x = 1.0; {out} = vec4(A39); }}\n"
    # 21 functions, each calling the one before twice: 2**20 calls once inlined (a 1.5 KB file)
    calls = before_main(ref, "float hostile_f0(float x) { return x * 0.5 + 0.25; }\n" + "".join(
        f"float hostile_f{k}(float x) {{ return hostile_f{k - 1}(x) + hostile_f{k - 1}(x); }}\n" for k in range(1, 21)))
    calls = at_end_of_main(calls, f"  {out} *= hostile_f20(0.5);\n")
    cases = "".join(f"      case {k}: x = {k}.0; break;\n" for k in range(1500))
    switch = feeding(f"    float x = 0.0;\n    switch (int(gl_FragCoord.x)) {{\n{cases}    }}\n", "x")
    tables = before_main(ref, "".join(f"const float hostile_t{k}[4096] = float[4096](" + ",".join("01"[i % 2] + "." for i in range(4096))
                                      + ");\n" for k in range(4)))
    tables = at_end_of_main(tables, f"  {out} *= hostile_t0[int(gl_FragCoord.x)] + hostile_t3[int(gl_FragCoord.y)];\n")
    return [
        Sample("endless-loop", endless.encode(), Status.timeout),
        Sample("1e8-iterations", long_loop.encode(), Status.timeout),
        Sample("expression-chain", chain.encode(), Status.rejected),
        Sample("macro-bomb", bomb.encode(), Status.rejected),
        Sample("nan-factory", nan.encode(), Status.graded),
        Sample("2MB-file", (ref + "// " + "x" * 2_000_000 + "\n").encode(), Status.rejected),
        Sample("binary-junk", bytes(range(256)) * 64, Status.rejected),
        Sample("empty", b"", Status.rejected),
        Sample("control-bytes", b"#version 410 core\n\x1b[2J\x07void main(){}", Status.rejected),
        Sample("syntax-error", syntax.encode(), Status.compile_error),
        Sample("function-macro-bomb", fbomb.encode(), Status.rejected),
        Sample("1e8-element-array", array.encode(), Status.rejected),
        Sample("call-bomb", calls.encode(), Status.rejected),
        Sample("1500-case-switch", switch.encode(), Status.rejected),
        Sample("4x4096-constant-arrays", tables.encode(), Status.rejected),
    ]


def never_seen(sample: Sample, k: int, output: str = "fc") -> Sample:
    """A copy of ``sample`` that no driver cache has seen, graded exactly like it.

    llvmpipe compiles each new fragment shader to machine code at its first draw (about 50 ms
    here) and keeps the result in Mesa's on-disk shader cache, so a shader graded before costs
    far less than a student's first upload. ``max(fc, vec4(-1000 - k))`` makes the program
    unique without changing any displayed pixel (values below 0 show black either way).
    """
    text = sample.data.decode("utf-8", "surrogateescape")  # one calibration shader is Shift_JIS
    line = f"  {output} = max({output}, vec4(-1000.0 - {k}.0));  // bench: unique per submission\n"
    return Sample(f"{sample.name}#{k}", at_end_of_main(text, line).encode("utf-8", "surrogateescape"), sample.expect)


BUSY_PROCESSES = 6  # CPU-bound processes beside the saturated mix: three per core here


@contextmanager
def saturated(n: int):
    """``n`` CPU-bound processes at normal priority for the duration of the block."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for h in hogs:
            h.kill()
            h.wait()


def limit_samples(a: assignment_mod.Assignment) -> list[Sample]:
    """Shaders at each limit of :mod:`grader.engine.precheck` (``graded``: the limit must grade
    well inside the CPU budget) and one step over it (``rejected``), built from the
    assignment's reference: what ``benchmarks/limits.py`` times and the tests hold the
    limits to. Each at-limit shader uses its limit as fully as the checks allow."""
    ref = (a.folder / a.spec.shaders.reference).read_text(encoding="utf-8", errors="replace")
    out = a.spec.render.fragment_output
    used = precheck.inlined_tokens(ref)

    def calls(levels: int) -> str:  # calls that share nothing: no common subexpression to fold
        chain = "float limit_f0(float x) { return sin(x) * 0.5 + 0.25; }\n" + "".join(
            f"float limit_f{k}(float x) {{ return limit_f{k - 1}(x) + limit_f{k - 1}(x * 1.1 + {k}.0); }}\n"
            for k in range(1, levels + 1))
        return at_end_of_main(before_main(ref, chain), f"  {out} *= limit_f{levels}(gl_FragCoord.x);\n")

    levels = next(k for k in range(1, 30) if precheck.inlined_tokens(calls(k + 1)) > precheck.MAX_INLINED_TOKENS)
    lines = (precheck.MAX_INLINED_TOKENS - used - 40) // 8  # `x=x*y+y;` is 8 tokens
    straight = at_end_of_main(ref, "  {\n    float y = fract(gl_FragCoord.x * 0.01), x = y;\n" + "x=x*y+y;\n" * lines
                              + f"    {out} *= fract(x);\n  }}\n")

    def switch(n: int) -> str:
        cases = "".join(f"      case {k}: x = {k}.0; break;\n" for k in range(n))
        return at_end_of_main(ref, f"  {{\n    float x = 0.0;\n    switch (int(gl_FragCoord.x)) {{\n{cases}    }}\n"
                                   f"    {out} *= x;\n  }}\n")

    def table(n: int) -> str:
        values = ",".join("01"[i % 2] + "." for i in range(n))
        return at_end_of_main(before_main(ref, f"const float limit_t[{n}] = float[{n}]({values});\n"),
                              f"  {out} *= limit_t[int(gl_FragCoord.x) % {n}];\n")

    def local(n: int) -> str:
        return at_end_of_main(ref, f"  {{\n    float a[{n}];\n    for (int i = 0; i < {n}; i++) a[i] = float(i) / {n}.0;\n"
                                   f"    {out} *= a[int(gl_FragCoord.x) % {n}];\n  }}\n")

    half_cases, half_table = precheck.MAX_CASE_LABELS // 2, precheck.MAX_ARRAY_ELEMENTS // 2
    both = at_end_of_main(before_main(switch(half_cases), f"const float limit_t[{half_table}] = float[{half_table}]("
                                      + ",".join("1." for _ in range(half_table)) + ");\n"),
                          f"  {out} *= limit_t[int(gl_FragCoord.y) % {half_table}];\n")
    n_cases, n_elements = precheck.MAX_CASE_LABELS, precheck.MAX_ARRAY_ELEMENTS
    return [
        Sample("calls-at-limit", calls(levels).encode(), Status.graded),
        Sample("calls-over-limit", calls(levels + 1).encode(), Status.rejected),
        Sample("straight-line-at-limit", straight.encode(), Status.graded),
        Sample("switch-at-limit", switch(n_cases).encode(), Status.graded),
        Sample("switch-over-limit", switch(n_cases + 1).encode(), Status.rejected),
        Sample("constant-array-at-limit", table(n_elements).encode(), Status.graded),
        Sample("constant-array-over-limit", table(n_elements + 1).encode(), Status.rejected),
        Sample("local-array-at-limit", local(n_elements).encode(), Status.graded),
        Sample("cases-and-array-at-limit", both.encode(), Status.graded),
    ]
