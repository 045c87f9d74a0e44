"""The one shader loading function.

A program ``NAME`` is ``shaders/NAME.vert`` plus ``shaders/NAME.frag`` (and
``NAME.geom`` if present). Files may pull in shared code with a line
``#include "file.glsl"`` (resolved in ``shaders/``, once per file, recursively);
``defines`` become ``#define KEY VALUE`` lines right after ``#version``.
"""
from __future__ import annotations

import re
from pathlib import Path

from game.data import shader_dir

SHADER_DIR = shader_dir()   # shaders/ in the repository, game.shaders once installed
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.M)


class ShaderError(RuntimeError):
    """A shader file is missing or does not compile/link; the message names the file."""


def _expand(path: Path, seen: set[Path]) -> str:
    if not path.is_file():
        raise ShaderError(f"shader file not found: {path}")
    text = path.read_text()

    def repl(m: re.Match) -> str:
        inc = (path.parent / m.group(1)).resolve()
        if inc in seen:
            return ""
        seen.add(inc)
        return f"// begin {m.group(1)}\n{_expand(inc, seen)}\n// end {m.group(1)}"

    return _INCLUDE.sub(repl, text)


def source(name: str, stage: str, defines: dict | None = None, shader_dir: Path | None = None) -> str:
    """The full text of one stage (``vert``/``frag``/``geom``) after includes and defines."""
    path = (shader_dir or SHADER_DIR) / f"{name}.{stage}"
    text = _expand(path, {path.resolve()})
    if defines:
        lines = text.split("\n")
        idx = next((i for i, ln in enumerate(lines) if ln.strip().startswith("#version")), -1)
        extra = [f"#define {k} {v}" for k, v in defines.items()]
        lines[idx + 1:idx + 1] = extra
        text = "\n".join(lines)
    return text


def program_names(shader_dir: Path | None = None) -> list[str]:
    """Every program in ``shaders/`` (each ``NAME.vert`` with its ``NAME.frag``)."""
    d = shader_dir or SHADER_DIR
    return sorted(p.stem for p in d.glob("*.vert"))


def load_program(ctx, name: str, defines: dict | None = None, shader_dir: Path | None = None):
    """Compile and link program ``name`` from ``shaders/``; raises :class:`ShaderError` naming the file."""
    d = shader_dir or SHADER_DIR
    vs = source(name, "vert", defines, d)
    fs = source(name, "frag", defines, d)
    gs = source(name, "geom", defines, d) if (d / f"{name}.geom").is_file() else None
    try:
        return ctx.program(vertex_shader=vs, fragment_shader=fs, geometry_shader=gs)
    except Exception as exc:  # moderngl.Error carries the driver's log
        raise ShaderError(f"shader program {name!r} ({d}/{name}.vert/.frag) failed: {exc}") from exc
