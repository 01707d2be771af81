"""Student text handling and driver diagnostics (text only, no GL)."""

import pytest

from grader import intake

VERTEX = (
    "#version 410 core\nout vec3 l;\nout vec3 h;\nout vec2 tc;\nvoid main(){}\n"
)


def test_bom_and_crlf_do_not_shift_lines():
    src = intake.decode(b"\xef\xbb\xbf\r\n\r\n#version 410 core\r\nvoid main(){}\r\n")
    assert src.compile_text.startswith("#version")
    assert src.line_offset == 2
    assert "byte-order mark" in src.notes[0]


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
