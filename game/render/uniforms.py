"""Writing uniforms by name, skipping the ones a program does not have (the GLSL compiler drops unused ones)."""
from __future__ import annotations


class UniformWriter:
    """``writer(program, {name: value})``: bytes values are written raw (matrices), the rest set as ``.value``.

    Why the cached name sets: ``name in program`` walks every member of a moderngl
    Program (it has no ``__contains__``), ~0.4 ms a frame over the renderer's uniform writes.
    One writer per renderer; its cache holds one entry per program it has seen."""

    def __init__(self) -> None:
        self._names: dict[int, frozenset] = {}

    def __call__(self, prog, values: dict) -> None:
        names = self._names.get(id(prog))
        if names is None:
            names = self._names[id(prog)] = frozenset(prog)
        for k, v in values.items():
            if k in names:
                if isinstance(v, bytes):
                    prog[k].write(v)
                else:
                    prog[k].value = v
