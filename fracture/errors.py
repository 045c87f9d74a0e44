"""Exception and warning types of the fracture library."""


class FractureError(ValueError):
    """Input the fracture library cannot work with.

    The message says what is wrong and what would be accepted instead.
    Subclasses ``ValueError`` so generic callers can catch it as bad input.
    """


class UnrepairableMeshError(FractureError):
    """The mesh is open or non-manifold and repair (hole filling, winding fixes) could not close it.

    Raised by :func:`fracture.prepare_mesh` (and so by every method). A class of
    its own so callers can tell "this is not a closed solid" from other bad input
    by type: the volume method falls back to the surface method on exactly this
    error, and a game may skip such an object instead of reporting a bug.

    Attributes
    ----------
    open_edges : bool
        True when edges stayed unpaired (open or non-manifold: several closed
        bodies touching along edges look like this), False when every edge is
        paired but the winding could not be made consistent.
    """

    def __init__(self, message: str, *, open_edges: bool = True):
        super().__init__(message)
        self.open_edges = bool(open_edges)


class FractureWarning(UserWarning):
    """Input was repaired or a method fell back; the result is still valid."""


class ImpactSnapWarning(FractureWarning):
    """The ``impact`` point lay outside the solid and was moved to the nearest surface point.

    A class of its own so callers whose impact points are approximate by
    nature (a physics engine's contact points) can filter exactly this one.
    """
