"""Package data: the GLSL sources (installed as ``game.shaders``; read through :mod:`game.data`)."""
