"""CPU mirrors of the shaders' colour curves."""
import numpy as np

from game.render.lighting import srgb_to_linear, tone_map


def test_srgb_to_linear_squares():
    assert srgb_to_linear((0.5, 1.0, 0.0)) == (0.25, 1.0, 0.0)


def test_tone_map_is_zero_at_black_and_increasing():
    x = np.linspace(0.0, 4.0, 200)
    y = tone_map(np.stack([x, x, x], axis=1))
    assert y.shape == (200, 3) and np.all(y[0] == 0.0)
    assert np.all(np.diff(y[:, 0]) > 0)
