"""game: a small ECS engine (pybullet physics, moderngl rendering) that hosts shatter's destruction."""
