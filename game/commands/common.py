"""Argument parsing shared by several sub-commands."""
from __future__ import annotations

from game.errors import UsageError
from game.render.settings import DEFAULTS as RENDER_DEFAULTS

#: The offscreen framebuffer size of ``run``, ``bench`` and ``demo`` as ``--size`` writes it.
DEFAULT_SIZE = f"{RENDER_DEFAULTS.size[0]}x{RENDER_DEFAULTS.size[1]}"


def parse_size(text: str) -> tuple[int, int]:
    """``"1280x720"`` -> ``(1280, 720)``; a UsageError that shows the expected form otherwise."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size must look like 1280x720, got {text!r}") from None
    if w < 64 or h < 64 or w > 8192 or h > 8192:
        raise UsageError(f"--size must be between 64x64 and 8192x8192, got {text!r}")
    return w, h
