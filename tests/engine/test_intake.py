"""Student text handling and driver diagnostics (text only, no GL)."""

import pytest

from grader.engine import assignment, explain, intake, precheck
from grader.lab import samples

VERTEX = (
    "#version 410 core\nout vec3 l;\nout vec3 h;\nout vec2 tc;\nvoid main(){}\n"
)


def test_bom_and_crlf_do_not_shift_lines():
    src = intake.decode(b"\xef\xbb\xbf\r\n\r\n#version 410 core\r\nvoid main(){}\r\n")
    assert src.compile_text.startswith("#version")
    assert src.line_offset == 2
    assert "byte-order mark" in str(src.notes[0])


def test_shift_jis_comments_are_accepted():
    text = "#version 410 core\n// 法線ベクトル\nvoid main(){}\n"
    src = intake.decode(text.encode("cp932"))
    assert src.encoding == "cp932"
    assert "法線" in src.text
    assert src.compile_text.isascii()
    assert src.compile_text.count("\n") == text.count("\n")


@pytest.mark.parametrize("data,why", [
    (b"", "empty"), (b"  \n\t\n", "empty"), (b"#version 410\x00core", "NUL"),
    (b"\x01\x02\x03binary", "control"), (b"x" * 70000, "limit"),
])
def test_rejections(data, why):
    with pytest.raises(intake.Rejected, match=why):
        intake.decode(data)


def test_deep_nesting_rejected():
    with pytest.raises(intake.Rejected, match="nest"):
        intake.decode(("#version 410 core\nfloat x = " + "(" * 300 + "1.0" + ")" * 300 + ";\n").encode())


def test_parse_mesa_nvidia_amd_logs_with_offset():
    mesa = "GLSL Compiler failed\n\nfragment_shader\n===============\n0:12(5): error: `nm' undeclared\n"
    assert [(d.line, d.message) for d in intake.parse_log(mesa, 3)] == [(15, "'nm' undeclared")]
    nv = '0(12) : error C1008: undefined variable "nm"\n'
    assert intake.parse_log(nv)[0].line == 12
    assert "undefined variable" in intake.parse_log(nv)[0].message
    amd = "ERROR: 0:7: 'nm' : undeclared identifier\nERROR: 1 compilation errors.  No code generated.\n"
    d = intake.parse_log(amd)
    assert d[0].line == 7 and "undeclared" in d[0].message


def test_missing_semicolon_points_at_the_line_lacking_it():
    text = "#version 410 core\nvoid main(){\n  float a = 1.0\n  float b = 2.0;\n}\n"
    log = "0:4(3): error: syntax error, unexpected BASIC_TYPE_TOK, expecting ',' or ';'\n"
    d = intake.parse_log(log, 0, text)[0]
    assert d.line == 3 and "missing ';'" in d.message


def test_interface_check_names_and_types():
    good = intake.decode(b"#version 410 core\nin vec3 l;\nin vec3 h;\nin vec2 tc;\nvoid main(){}\n")
    assert intake.check_interface(good, VERTEX) == []
    renamed = intake.decode(b"#version 410 core\n// in vec3 x;\nin vec3 light;\nin vec2 tc;\nvoid main(){}\n")
    problems = intake.check_interface(renamed, VERTEX)
    assert len(problems) == 1 and problems[0].line == 3 and "'light'" in problems[0].message
    retyped = intake.decode(b"#version 410 core\nsmooth in vec4 l;\nvoid main(){}\n")
    assert "vec4" in intake.check_interface(retyped, VERTEX)[0].message


def test_exponential_macros_rejected_but_normal_macros_fine():
    bomb = "#version 410 core\n" + "".join(f"#define A{i} A{i-1} A{i-1}\n" for i in range(1, 30))
    with pytest.raises(intake.Rejected, match="expands"):
        intake.decode(bomb.encode())
    ok = "#version 410 core\n#define KSHI 40.0\n#define SQ(x) ((x) * (x))\nvoid main(){ float a = SQ(KSHI); }\n"
    intake.decode(ok.encode())


def test_comments_and_white_space_do_not_count_toward_a_statement():
    """A correct shader with ~18 KB of commented-out code was refused as one long statement."""
    old = "  // float old = 1.0 + 2.0 + 3.0; commented out code, kept for later\n" * 350
    text = "#version 410 core\nout vec4 fc;\n/*\n" + old + "*/\nvoid main(){ fc = vec4(1.0); }\n"
    assert len(text) > precheck.MAX_STATEMENT
    intake.decode(text.encode())
    spaced = "#version 410 core\nout vec4 fc;\nvoid main(){ fc = vec4(1.0" + " " * 20000 + "); }\n"
    intake.decode(spaced.encode())
    chain = "#version 410 core\nfloat f(float x) { return " + "x+" * 10000 + "x; }\n"
    longest = len("#version410corefloatf(floatx){return") + 20001
    with pytest.raises(intake.Rejected, match=f"one statement is {longest:,} characters long"):
        intake.decode(chain.encode())


def test_function_like_macro_bomb_refused_at_its_definition():
    nested = "".join(f"#define D{k}(x) D{k-1}(D{k-1}(x))\n" for k in range(2, 7))
    bomb = "#version 410 core\n#define D1(x) x x\n" + nested + "float f(float x) { return D6(D6(x)); }\n"
    with pytest.raises(intake.Rejected) as why:
        intake.decode(bomb.encode())
    assert str(why.value) == "macro 'D6' repeats its argument 4,294,967,296 times; the grader accepts at most 100,000 tokens per macro"
    # applied, not defined, too big: D4 repeats its argument 256 times, D4(D4(D4(x))) 16.7 million
    # times, beside the function's ten other tokens
    applied = "#version 410 core\n#define D1(x) x x\n" + "".join(nested.splitlines(True)[:3]) + "float f(float x) { return D4(D4(D4(x))); }\n"
    with pytest.raises(intake.Rejected, match="the shader's macros expand to about 16,777,226 tokens"):
        intake.decode(applied.encode())
    fine = "#version 410 core\n#define SQ(x) ((x) * (x))\n#define QUAD(x) SQ(SQ(x))\nvoid main(){ float a = QUAD(QUAD(2.0)); }\n"
    intake.decode(fine.encode())


@pytest.mark.parametrize("decl,elements,line", [
    ("float big[100000000];", 100_000_000, 3), ("const int N = 1000;\nvec4 grid[N][N];", 1_000_000, 4),
    ("#define SIZE (0x100 * 64)\nfloat a[SIZE];", 16_384, 4), ("float[5000] b;", 5_000, 3),
    ("const float t[1024] = float[1024](0.0);", 1_024, 3),
])
def test_absurd_arrays_refused(decl, elements, line):
    text = f"#version 410 core\nout vec4 fc;\n{decl}\nvoid main(){{ fc = vec4(1.0); }}\n"
    with pytest.raises(intake.Rejected) as why:
        intake.decode(text.encode())
    assert str(why.value) == f"line {line}: an array of {elements:,} elements; the grader accepts at most 512"


def test_sound_arrays_and_unknown_sizes_pass():
    text = ("#version 410 core\nout vec4 fc;\nconst int K = 16;\nuniform float w[K];\nvec2 o[4 * K];\n"
            "void main(){ float a[3]; int i = int(w[0]); fc = vec4(o[i * 1000000].x); }\n")
    intake.decode(text.encode())


def test_line_directives_do_not_move_the_reported_line():
    src = intake.decode(b"#version 410 core\n#line 1000\nvoid main(){}\n")
    assert src.compile_text == "#version 410 core\n\nvoid main(){}\n"
    assert [str(n) for n in src.notes] == ["ignored 1 #line directive(s), so messages name the lines of your file"]


def test_preprocessor_errors_are_on_the_students_line():
    log = "0:26(1): preprocessor error: #error students wrote this\n"
    assert [(d.line, d.severity, d.message) for d in intake.parse_log(log, 3)] == [(29, "error", "#error students wrote this")]


def test_a_syntax_error_past_the_last_line_does_not_crash_the_mapping():
    text = "#version 410 core\nvoid main(){\n  float a = 1.0\n"
    log = "0:1004(3): error: syntax error, unexpected BASIC_TYPE_TOK, expecting ',' or ';'\n"
    d = intake.parse_log(log, 0, text)[0]
    assert d.line == 3 and "missing ';'" in d.message


@pytest.mark.parametrize("data,message", [
    (b"", "file is empty"), (b"\xef\xbb\xbf \n\t", "file is empty"),
    (b"#version 410 core\x00", "this is not a shader: the file is binary data (it holds NUL bytes), not GLSL source text; "
                               "upload your shader's source (the .frag file)"),
    (b"\xef\xbb\xbf#version\x1b[2J\x07", "this is not a shader: the file is binary data (it holds 2 control byte(s)), not GLSL "
                                     "source text; upload your shader's source (the .frag file)"),
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "this is not a shader: the file is a PNG image, not GLSL source text; upload "
                                            "your shader's source (the .frag file)"),
])
def test_the_service_door_and_decode_screen_bytes_alike(data, message):
    for check in (intake.decode, intake.check_text):
        with pytest.raises(intake.Rejected) as why:
            check(data)
        assert str(why.value) == message, check


def test_the_door_refuses_what_no_course_encoding_decodes():
    junk = b"void main() {}\n\x81\x20\x81\x20"  # a Shift_JIS lead byte before a space: no encoding takes it
    with pytest.raises(intake.Rejected, match=r"not UTF-8 \(or Shift_JIS / EUC-JP\) text"):
        intake.check_text(junk)
    assert intake.decode(junk, precheck=False).encoding == "latin-1"  # grading still shows it (as Latin-1)
    sjis = "\ufeff#version 410 core\n// 法線\nvoid main(){}\n".encode("utf-8")
    intake.check_text(sjis)
    intake.check_text("// 法線\nvoid main(){}\n".encode("cp932"))


def test_line_prefix_is_written_once():
    from grader.engine.result import Diagnostic, line_prefix

    assert str(intake.Diagnostic(4, "error", "'nm' undeclared")) == "line 4: 'nm' undeclared"
    assert str(intake.Diagnostic(None, "error", "no main")) == "no main"
    assert Diagnostic(line=4, message="x").located() == "line 4: x" and Diagnostic(message="x").located() == "x"
    assert line_prefix(0) == ""


def test_a_long_driver_message_is_clipped_and_the_diagnostics_are_bounded():
    """A driver echoes the student's ``#error`` text into its log: what is kept is bounded."""
    long = "0:3(1): preprocessor error: #error " + ", on ;" * 10000
    (d,) = intake.parse_log(long)
    assert d.line == 3 and len(d.message) <= 301 and d.message.endswith("…")
    many = "\n".join(f"0:{i}(1): error: `x{i}' undeclared" for i in range(1, 200))
    assert len(intake.parse_log(many)) == 50
    padded = "int n = 1 " * 20000 + "; int m = 4;"  # no ';' for 200 KB: each match attempt is bounded
    assert precheck._INT_CONST.findall(padded)[-1] == ("m", "4")


BODY = "#version 410 core\nin vec2 tc;\nout vec4 fc;\n"


def _calls(levels: int, per_level: int = 2, vary: bool = False) -> str:
    """``levels`` functions, each calling the one before ``per_level`` times: per_level**levels
    calls of f0 once inlined."""
    text = BODY + "float f0(float x) { return x * 0.5 + 0.25; }\n"
    for k in range(1, levels + 1):
        calls = " + ".join(f"f{k - 1}(x{f' + {j}.0' if vary else ''})" for j in range(per_level))
        text += f"float f{k}(float x) {{ return {calls}; }}\n"
    return text + f"void main(void) {{ fc = vec4(f{levels}(tc.x)); }}\n"


def test_a_call_bomb_is_refused_before_the_compiler_sees_it():
    """21 functions, each calling the previous twice: 2**20 calls once inlined, which crashed
    Mesa (signal 11) on two workers per upload. The count is the inlined size, exactly."""
    with pytest.raises(intake.Rejected) as why:
        intake.decode(_calls(20).encode())
    # f0's body (return x * 0 . 5 + 0 . 25 ;) and every f_k's (return f ( x ) + f ( x ) ;) are 11
    # tokens: f_k inlined is 11 + 2 f_(k-1); main's body is 12 plus f20; outside the bodies: the 8
    # of the declarations, 7 per function (float f_k ( float x ) {), 6 for void main ( void ) {
    inlined = [11]
    for _ in range(20):
        inlined.append(11 + 2 * inlined[-1])
    total = 8 + 21 * 7 + 6 + sum(inlined) + 12 + inlined[-1]
    assert total == 69_205_925
    assert str(why.value) == (f"the shader is {total:,} tokens once its function calls are inlined (as the compiler "
                              "does); the grader accepts at most 32,768")


def test_calls_through_macros_and_overloads_count_and_sound_helpers_pass():
    """Calls a macro writes count as written calls do (``##`` pasting included), an overloaded
    name counts as its largest body, a prototype adds nothing, recursion does not hang the check,
    and a shader with helpers called a few times each is far below the limit."""
    pasted = BODY + "#define CALL(n, x) f ## n(x) + f ## n(x)\nfloat f0(float x) { return x; }\n" + "".join(
        f"float f{k}(float x) {{ return CALL({k - 1}, x); }}\n" for k in range(1, 21)) + "void main(){ fc = vec4(f20(tc.x)); }\n"
    with pytest.raises(intake.Rejected, match="once its function calls are inlined"):
        intake.decode(pasted.encode())
    overloaded = BODY + "float g(float x);\nfloat g(float x) { return x; }\nfloat g(vec2 v) { return v.x + v.y + 1.0; }\n" \
        "float f(float x) { return g(x) + g(x); }\nvoid main(){ fc = vec4(f(tc.x)); }\n"
    tokens = precheck._program_tokens(precheck.strip_comments(overloaded))
    bodies, _ = precheck._functions(tokens)
    assert {n: [len(b) for b in o] for n, o in bodies.items()} == {"g": [3, 13], "f": [11], "main": [12]}
    intake.decode(overloaded.encode())
    recursive = BODY + "float f(float x) { return f(x) + f(x); }\nvoid main(){ fc = vec4(f(tc.x)); }\n"
    intake.decode(recursive.encode())  # the compiler refuses recursion itself, with a line
    intake.decode(_calls(8).encode())  # 256 calls of a small helper: 16,873 tokens inlined


@pytest.mark.parametrize("name", assignment.available())
def test_each_limit_is_reachable_and_one_step_over_it_is_refused(name):
    """The lab's shaders at each limit pass the pre-check on every assignment, and one step over
    it (one more call level, case label or array element) is refused: the shaders that
    benchmarks/limits.py times (docs/PERFORMANCE.md) are exactly at the limits the README states,
    and tests/engine/test_assignments.py grades them."""
    verdicts = {}
    for sample in samples.limit_samples(assignment.load(name)):
        try:
            intake.decode(sample.data)
            verdicts[sample.name] = "graded"
        except intake.Rejected:
            verdicts[sample.name] = "rejected"
    assert verdicts == {s.name: s.expect.value for s in samples.limit_samples(assignment.load(name))}
    assert set(verdicts.values()) == {"graded", "rejected"}


def test_case_labels_over_all_switches_are_bounded():
    cases = "".join(f"  case {k}: x = {k}.0; break;\n" for k in range(129))
    one = BODY + "void main(){ float x = 0.0;\n switch (int(tc.x)) {\n" + cases + " default: break; }\n fc = vec4(x); }\n"
    intake.decode(one.encode())  # 130 labels
    two = one.replace("fc = vec4(x);", "switch (int(tc.y)) {\n" + cases + " }\n fc = vec4(x);")
    with pytest.raises(intake.Rejected) as why:
        intake.decode(two.encode())
    assert str(why.value) == "the shader's switch statements have 259 case labels; the grader accepts at most 256"
    macro = BODY + "#define C(k) case k: x = 1.0; break;\nvoid main(){ float x = 0.0; switch (int(tc.x)) {\n" + \
        "".join(f"C({k})\n" for k in range(300)) + "}\n fc = vec4(x); }\n"
    with pytest.raises(intake.Rejected, match="300 case labels"):
        intake.decode(macro.encode())


def test_array_elements_count_over_the_whole_shader_and_once_per_array():
    """Four 4,096-element constant arrays timed out within the old per-array limit: now every
    array of the shader counts toward one limit, an array once however often it is indexed or
    built (``float[512](...)`` names no array), and the line is where the total passed it."""
    fine = BODY + "const float a[256] = float[256](0.0);\nuniform float w[200];\n" \
               "void main(){ float b[56]; b[55] = a[255] + w[199]; fc = vec4(b[55] + a[3]); }\n"
    intake.decode(fine.encode())  # 256 + 200 + 56 = 512
    over = fine.replace("float b[56]; b[55]", "float b[57]; b[56]")
    with pytest.raises(intake.Rejected) as why:
        intake.decode(over.encode())
    assert str(why.value) == "line 6: the shader's arrays have 513 elements in all; the grader accepts at most 512"


def test_case_labels_and_array_elements_share_one_budget():
    """Either may be used up alone, but not both at once: together they are one limit's worth."""
    cases = "".join(f"  case {k}: x = {k}.0; break;\n" for k in range(200))
    labels = BODY + "void main(){ float x = 0.0;\n switch (int(tc.x)) {\n" + cases + " }\n fc = vec4(x); }\n"
    intake.decode(labels.encode())  # 200 of 256
    both = labels.replace("void main(){", "const float t[300] = float[300](0.0);\nvoid main(){").replace(
        "fc = vec4(x);", "fc = vec4(x + t[int(tc.y)]);")
    with pytest.raises(intake.Rejected) as why:
        intake.decode(both.encode())
    assert str(why.value) == ("together, the shader's 200 case labels (limit 256) and 300 array elements (limit 512) are "
                              "more than the grader accepts: they share one budget")


def test_every_shipped_shader_is_far_inside_the_limits():
    """Every reference and calibration shader of every assignment passes, at under a tenth of
    the token limit (the largest is about 500 tokens)."""
    for name in assignment.available():
        a = assignment.load(name)
        for path in [a.folder / a.spec.shaders.reference, a.folder / a.spec.shaders.starter,
                     *(a.folder / "calibration" / s.file for s in a.calibration.shaders)]:
            text = path.read_bytes().decode("utf-8", "surrogateescape")
            intake.decode(path.read_bytes())
            assert precheck.inlined_tokens(text) < precheck.MAX_INLINED_TOKENS / 10, path


# --- explanations beside the driver's words (grader/engine/explain.py); logs as Mesa 22.3.6 wrote them ---

def _mesa(*lines: str) -> str:
    return "GLSL Compiler failed\n\nfragment_shader\n===============\n" + "\n".join(lines) + "\n"


SHADER = ("#version 410 core\nin vec3 l;\nout vec4 fc;\nvoid main(void)\n{\n  vec3 nn = normalize(l);\n"
          "  fc = vec4(nn, 1.0);\n")  # no closing brace: Mesa reports the end of the file


def _explained(log: str, text: str | None = None, offset: int = 0) -> list[tuple[int | None, str | None, dict]]:
    return [(d.line, explain.kind_of(d.explanation), dict(d.explanation.params) if d.explanation else {})
            for d in intake.parse_log(log, offset, text)]


def test_a_missing_closing_brace_is_explained_on_the_unclosed_brace():
    assert _explained(_mesa("0:7(22): error: syntax error, unexpected end of file"), SHADER) == [
        (5, "unbalanced_braces", {"end": 7})]
    assert _explained(_mesa("0:7(22): error: syntax error, unexpected end of file")) == [  # no text: the driver's line
        (7, "unbalanced_braces", {})]


def test_a_similar_name_is_suggested_and_cascades_get_no_explanation():
    log = _mesa("0:6(22): error: `nm' undeclared",
                "0:6(12): error: no matching function for call to `normalize(error)'; candidates are:",
                "0:6(12): error:    float normalize(float)")
    d = intake.parse_log(log, 0, SHADER.replace("normalize(l)", "normalize(nm)") + "  vec3 nnn = l;\n}\n")
    assert [(x.line, explain.kind_of(x.explanation)) for x in d] == [(6, "undeclared"), (6, None)]
    assert d[1].candidates == ["float normalize(float)"]  # folded into its error
    assert d[0].explanation is not None and d[0].explanation.params == {"name": "nm", "similar": "nn"}
    assert d[0].message == "'nm' undeclared"  # the driver's words stay as they were


def test_lineless_link_and_compile_messages_are_put_on_the_line_they_are_about():
    text = "#version 410 core\nin vec4 h;\nout vec4 fc;\nvoid main(void)\n{\n  gl_FragColor = h;\n  fc = h;\n}\n"
    link = ("GLSL Linker failed\n\nProgram\n=======\nerror: vertex shader output `h' declared as type `vec3', "
            "but fragment shader input declared as type `vec4'\n")
    assert _explained(link, text) == [(2, "interface_type", {"vertex_type": "vec3"})]
    both = _mesa("0:0(0): error: fragment shader writes to both `gl_FragColor' and `fc'")
    assert _explained(both, text) == [(6, "core_profile", {"name": "fc"})]
    lacks = "GLSL Linker failed\n\nProgram\n=======\nerror: fragment shader lacks `main'\n"
    assert _explained(lacks, text.replace("void main", "void Main")) == [(4, "missing_main", {"name": "Main"})]
    assert _explained(lacks, "#version 410 core\n") == [(None, "missing_main", {})]


def test_int_float_and_size_mismatches_are_told_apart():
    log = _mesa("0:3(2): error: initializer of type vec2 cannot be assigned to variable of type ivec2",
                "0:4(2): error: initializer of type vec4 cannot be assigned to variable of type vec3",
                "0:5(13): error: could not implicitly convert float to int",
                "0:6(2): error: value of type vec4 cannot be assigned to variable of type error")
    assert [(line, kind) for line, kind, _ in _explained(log)] == [(3, "int_float"), (4, "type_mismatch"), (5, "int_float"),
                                                                  (6, None)]


def test_core_profile_uses_skip_comments_and_name_the_first_line():
    text = ("#version 410 core\n// texture2D(x) in a comment\nvarying vec2 tc;\nuniform sampler2D c;\nvoid main(void)\n{\n"
            "  gl_FragColor = texture2D(c, tc) + texture2D(c, tc);\n}\n")
    assert explain.core_profile_uses(text) == [("varying", "in", 3), ("texture2D", "texture()", 7),
                                               ("gl_FragColor", "out vec4", 7)]
    assert explain.core_profile_uses(text.replace("varying", "in").replace("texture2D", "texture")
                                     .replace("gl_FragColor", "fc")) == []


def test_a_candidate_list_folds_into_its_error_and_a_repeat_goes_with_its_list():
    """Mesa lists every overload after "candidates are:", each a message on the same line (some 60
    for texture()): one error, its list in ``candidates``; a repeated error is dropped with its list."""
    texture = [f"0:4(7): error:    vec4 texture(sampler{n}D, vec{n})" for n in (2, 3)]
    log = _mesa("0:4(7): error: no matching function for call to `texture(vec3, vec2)'; candidates are:", *texture,
                "0:4(7): error: no matching function for call to `texture(vec3, vec2)'; candidates are:", *texture,
                "0:5(7): error:    vec4 texture(sampler2D, vec2)",  # another line: its own message
                "0:6(2): error: `nm' undeclared")
    d = intake.parse_log(log)
    assert [(x.line, x.message, x.candidates) for x in d] == [
        (4, "no matching function for call to 'texture(vec3, vec2)'; candidates are:",
         ["vec4 texture(sampler2D, vec2)", "vec4 texture(sampler3D, vec3)"]),
        (5, "vec4 texture(sampler2D, vec2)", []), (6, "'nm' undeclared", [])]
    assert explain.kind_of(d[0].explanation) == "wrong_arguments"
    assert d[0].explanation is not None and d[0].explanation.params == {"name": "texture", "have": "vec3"}


def test_names_of_the_vertex_shader_and_the_slides_are_explained_even_where_the_compiler_stopped():
    """Every assignment's own vertex names (from its vertex shader and spec), on lines Mesa named
    and on lines it never reached (a syntax error stops it)."""
    for name in assignment.available():
        a = assignment.load(name)
        stages = explain.Stages.of(a.vertex_source(), a.spec)
        outputs = tuple(intake.stage_io(a.vertex_source(), "out"))
        assert stages.vertex_outputs == outputs and "gl_Position" in stages.vertex_only
        assert set(a.spec.uniforms) | set(a.spec.mesh.attributes) <= set(stages.vertex_only) - set(outputs)
        for own in (a.spec.shaders.reference, a.spec.shaders.starter):  # the course's own shaders use none
            assert stages.unreached(a.read(own)) == [], (name, own)
        mvp = next(u for u, what in a.spec.uniforms.items() if what == "modelview_projection")
        pos = next(n for n, what in a.spec.mesh.attributes.items() if what == "position")
        text = f"#version 410 core\nout vec4 fc;\nvoid main(void)\n{{\n  fc = vec4(1.0)\n  gl_Position = {mvp} * {pos};\n}}\n"
        log = _mesa("0:6(3): error: syntax error, unexpected IDENTIFIER, expecting ',' or ';'")
        d = intake.parse_log(log, 0, text, stages)
        assert [(x.line, explain.kind_of(x.explanation)) for x in d] == [(5, "missing_semicolon"), (6, "vertex_stage")]
        assert d[1].explanation is not None and d[1].explanation.params == {
            "names": f"gl_Position, {mvp}, {pos}", "outputs": ", ".join(outputs)}
        said = intake.parse_log(_mesa(f"0:6(3): error: `{mvp}' undeclared", f"0:6(3): error: `{pos}' undeclared"),
                                0, text, stages)
        assert [(x.line, x.explanation) for x in said] == [(6, d[1].explanation), (6, None)]  # once a line
    a = assignment.load("parallax")  # its reference has a local nv: assigning one is not a pasted vertex line
    stages = explain.Stages.of(a.vertex_source(), a.spec)
    text = "#version 410 core\nin vec3 v;\nout vec4 fc;\nvoid main(void)\n{\n  nv = normalize(v);\n  fc = vec4(nv, 1.0);\n}\n"
    d = intake.parse_log(_mesa("0:6(3): error: `nv' undeclared", "0:7(13): error: `nv' undeclared"), 0, text, stages)
    assert [(x.line, explain.kind_of(x.explanation)) for x in d] == [(6, "undeclared"), (7, "undeclared")]
    a = assignment.load("ggsample09")
    stages = explain.Stages.of(a.vertex_source(), a.spec)
    text = "#version 410 core\nuniform sampler2D normal;\nin vec2 tc;\nout vec4 fc;\nvoid main(void)\n{\n  fc = texture(nmap, tc);\n}\n"
    (d,) = intake.parse_log(_mesa("0:7(16): error: `nmap' undeclared"), 0, text, stages)
    assert d.explanation is not None and d.explanation.params == {"name": "nmap", "sampler": "normal", "type": "sampler2D"}
    (d,) = intake.parse_log(_mesa("0:1(1): error: something else"), 0, text, stages)[1:]  # a line Mesa never named
    assert d.line == 7 and explain.kind_of(d.explanation) == "undeclared" and d.explanation.params["sampler"] == "normal"


def test_aliases_are_glsl_names_not_samplers():
    data = {"sampler": "normal", "unit": 1, "kind": "normal_from_height", "builtin": "terrain_height"}
    spec = assignment.load("ggsample09").spec.model_dump()
    for bad in (["color"], ["nmap", "nmap"], ["n map"]):
        with pytest.raises(ValueError, match="alias"):
            assignment.Spec.model_validate({**spec, "textures": [{**data, "aliases": bad}, {**data, "sampler": "color", "unit": 0}]})
