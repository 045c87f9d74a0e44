"""Package data: the shipped TOML scenarios (installed as ``game.scenarios``; read through :mod:`game.data`)."""
