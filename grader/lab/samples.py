"""The shaders the lab tools and tests grade: an assignment's calibration set, the hostile
inputs a service sees every week, never-seen copies (cold driver cache), and a way to saturate
the machine while grading them."""

from __future__ import annotations

import subprocess
import sys
from contextlib import contextmanager
from dataclasses import dataclass

from grader.engine import assignment as assignment_mod
from grader.engine.result import Status


@dataclass
class Sample:
    name: str
    data: bytes
    expect: Status | None = None  # the verdict a hostile sample must get


def calibration_samples(a: assignment_mod.Assignment) -> list[Sample]:
    files = [a.folder / a.spec.shaders.reference] + [a.folder / "calibration" / b.file for b in a.calibration.shaders]
    return [Sample(f.name, f.read_bytes()) for f in files]


def hostile_samples(a: assignment_mod.Assignment) -> list[Sample]:
    """The kinds of hostile input the service sees every week."""
    ref = (a.folder / a.spec.shaders.reference).read_text()
    fc = "  fc = texture(color, tc)"
    assert fc in ref
    endless = ref.replace(fc, "  float x = tc.x;\n  while (x >= 0.0) { x += 1.0; if (x > 1e30) x = 0.0; }\n  fc = x * texture(color, tc)", 1)
    long_loop = ref.replace(fc, "  float x = tc.x;\n  for (int i = 0; i < 100000000; ++i) x = fract(x * 1.0001 + 0.1);\n  fc = x * texture(color, tc)", 1)
    chain = ref.replace("void main(void)", "float f(float x) { return " + " + ".join(["x * 1.0001"] * 3400) + "; }\nvoid main(void)")
    bomb = "#version 410 core\n" + "".join(f"#define A{i} A{i-1} A{i-1}\n" for i in range(1, 40)).replace("A0 A0", "x x")
    bomb += "out vec4 fc;\nvoid main() { float x = 1.0; fc = vec4(A39); }\n"
    nan = ref.replace(fc, "  fc = sqrt(tc.x - 0.5) * texture(color, tc)", 1)
    fbomb = ref.replace("void main(void)", "#define D1(x) x x\n" + "".join(
        f"#define D{k}(x) D{k-1}(D{k-1}(x))\n" for k in range(2, 7)) + "float f(float x) { return D6(D6(x)); }\nvoid main(void)")
    array = ref.replace(fc, "  float big[100000000];\n  big[int(tc.x)] = 1.0;\n  fc = big[0] * texture(color, tc)", 1)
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
        Sample("syntax-error", ref.replace("normalize(l);", "normalize(l)").encode(), Status.compile_error),
        Sample("function-macro-bomb", fbomb.encode(), Status.rejected),
        Sample("1e8-element-array", array.encode(), Status.rejected),
    ]


def never_seen(sample: Sample, k: int, output: str = "fc") -> Sample:
    """A copy of ``sample`` that no driver cache has seen, graded exactly like it.

    llvmpipe compiles each new fragment shader to machine code at its first draw (about 50 ms
    here) and keeps the result in Mesa's on-disk shader cache, so a shader graded before costs
    far less than a student's first upload. ``max(fc, vec4(-1000 - k))`` makes the program
    unique without changing any displayed pixel (values below 0 show black either way).
    """
    text = sample.data.decode("utf-8", "surrogateescape")  # one calibration shader is Shift_JIS
    end = text.rstrip().rfind("}")
    line = f"  {output} = max({output}, vec4(-1000.0 - {k}.0));  // bench: unique per submission\n"
    return Sample(f"{sample.name}#{k}", (text[:end] + line + text[end:]).encode("utf-8", "surrogateescape"), sample.expect)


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
