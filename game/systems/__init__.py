"""Systems, one per module, run each frame in the order of :data:`ORDER` (by game/loop.py).

Each module has one entry point ``run(world, frame)``; ``frame`` is a
:class:`game.loop.Frame` (delta, physics steps this frame, interpolation alpha).

1. ``script``          - scheduled actions due by this frame's simulated time (scenario projectiles,
                         break requests); they *post* events.
2. ``wake``            - thaws the frozen bodies that a moving body is about to touch this frame.
3. ``physics``         - the frame's fixed pybullet steps, all transforms read in one pass, contacts
                         touching destructible bodies *posted* as :class:`game.events.Contact`.
4. ``ghosts``          - fragments that started as ghosts (siblings ignoring each other) and no longer
                         overlap get their normal collision filter back.
5. ``break_detection`` - **the delivery point**: the loop calls ``world.events.deliver()`` right before it,
                         so the contacts and break requests posted so far this frame become readable here
                         and nowhere earlier; decides which entities break this frame.
6. ``breaking``        - carries the breaks out: at once (``break_mode`` "immediate"), or as jobs spread
                         over frames within ``break_budget_ms`` that replace the object in one swap.
7. ``sleep``           - freezes bodies at rest for ``sleep_after_s`` (static, each on its own); counts the
                         awake ones.
8. ``cleanup``         - despawns resting/fallen/far fragments, then ``world.flush()`` (the only point
                         where entities disappear).
9. ``render``          - interpolates transforms and draws; imported lazily, run only with a renderer.
"""

ORDER = ("script", "wake", "physics", "ghosts", "break_detection", "breaking", "sleep", "cleanup", "render")
#: The system before which queued events are delivered.
DELIVERY_POINT = "break_detection"
