"""Systems, one per module, run each frame in the order of ``ORDER``.

Each module exposes one entry point ``run(world, frame)`` where ``frame`` is a
:class:`game.loop.Frame` (delta, physics steps this frame, interpolation alpha).
Frame order (see game/loop.py):

1. ``script``      - scripted events due now (projectiles, break requests from scenarios/keys)
2. ``physics``     - the fixed steps: step pybullet, read all transforms in one pass, post contacts
3. ``destruction`` - deliver queued contacts/break requests, fracture, spawn fragments
4. ``cleanup``     - despawn fragments at rest or fallen far away, then ``world.flush()``
5. ``render``      - interpolate transforms, upload them once, draw all passes
"""
