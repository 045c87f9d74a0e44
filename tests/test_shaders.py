"""Every shader file in shaders/ compiles and links (and is used by some program)."""
import pytest

from game.render.shaders import SHADER_DIR, ShaderError, load_program, program_names, source

pytestmark = pytest.mark.gl

PROGRAMS = program_names()


def test_programs_found():
    assert {"mesh", "shadow", "ground"} <= set(PROGRAMS)


@pytest.mark.parametrize("name", PROGRAMS)
def test_program_compiles_and_links(gl_ctx, name):
    prog = load_program(gl_ctx, name)
    try:
        assert len(list(prog)) > 0
    finally:
        prog.release()


def test_every_file_is_part_of_a_program():
    used = set()
    for name in PROGRAMS:
        for stage in ("vert", "frag", "geom"):
            path = SHADER_DIR / f"{name}.{stage}"
            if path.is_file():
                used.add(path.name)
                text = source(name, stage)
                used.update(p.name for p in SHADER_DIR.glob("*.glsl") if f"// begin {p.name}" in text)
    files = {p.name for p in SHADER_DIR.iterdir() if p.suffix in (".vert", ".frag", ".geom", ".glsl")}
    assert files == used, f"shader files not reachable from any program: {sorted(files - used)}"


def test_broken_shader_names_the_file(gl_ctx, tmp_path):
    (tmp_path / "bad.vert").write_text("#version 330\nvoid main() { gl_Position = vec4(oops); }\n")
    (tmp_path / "bad.frag").write_text("#version 330\nout vec4 c; void main() { c = vec4(1); }\n")
    with pytest.raises(ShaderError, match="bad"):
        load_program(gl_ctx, "bad", shader_dir=tmp_path)


def test_missing_shader_is_a_clear_error(gl_ctx, tmp_path):
    with pytest.raises(ShaderError, match="not found"):
        load_program(gl_ctx, "nope", shader_dir=tmp_path)


def test_defines_follow_version(tmp_path):
    (tmp_path / "d.vert").write_text("#version 330\nvoid main() {}\n")
    text = source("d", "vert", {"FOO": 3}, tmp_path)
    assert text.splitlines()[:2] == ["#version 330", "#define FOO 3"]
