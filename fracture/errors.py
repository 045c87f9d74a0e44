"""Exception and warning types of the fracture library."""


class FractureError(ValueError):
    """Input the fracture library cannot work with.

    The message says what is wrong and what would be accepted instead.
    Subclasses ``ValueError`` so generic callers can catch it as bad input.
    """


class FractureWarning(UserWarning):
    """Input was repaired or a method fell back; the result is still valid."""


class ImpactSnapWarning(FractureWarning):
    """The ``impact`` point lay outside the solid and was moved to the nearest surface point.

    A class of its own so callers whose impact points are approximate by
    nature (a physics engine's contact points) can filter exactly this one.
    """
