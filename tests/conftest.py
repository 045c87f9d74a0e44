"""Shared fixtures. One GL context for the whole session (EGL, headless)."""
import os

import pytest

ON_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def require(condition: bool, why: str):
    """Skip locally when something optional is missing; on CI it is an error, never a skip."""
    if condition:
        return
    if ON_CI:
        pytest.fail(f"required on CI: {why}")
    pytest.skip(why)


@pytest.fixture(scope="session")
def gl_ctx():
    """A headless EGL moderngl context shared by every GL test."""
    try:
        import moderngl

        ctx = moderngl.create_standalone_context(backend="egl")
    except Exception as exc:  # missing libEGL / Mesa
        require(False, f"EGL context unavailable: {exc}")
    yield ctx
    ctx.release()
