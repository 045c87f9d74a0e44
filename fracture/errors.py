"""Exception and warning types of the fracture library."""


class FractureError(ValueError):
    """Input the fracture library cannot work with.

    The message says what is wrong and what would be accepted instead.
    Subclasses ``ValueError`` so generic callers can catch it as bad input.
    """


class UnrepairableMeshError(FractureError):
    """The mesh is open or non-manifold and repair could not make a solid of it.

    Open meshes with a visible volume are closed (hole filling, or the
    generalized-winding-number solid of :mod:`fracture.solid_repair`); this
    is raised for meshes that enclose no volume, non-orientable ones, and
    closed bodies touching along edges (``closed_bodies``).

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
    closed_bodies : bool
        True when the mesh is several bodies that are each closed but touch
        along edges: the volume method merges those by a boolean union, so
        the surface method falls back to it. False otherwise (open meshes that
        enclose no volume: no method can break them).
    """

    def __init__(self, message: str, *, open_edges: bool = True, closed_bodies: bool = False):
        super().__init__(message)
        self.open_edges = bool(open_edges)
        self.closed_bodies = bool(closed_bodies)


class FractureWarning(UserWarning):
    """Input was repaired or a method fell back; the result is still valid."""


class ImpactSnapWarning(FractureWarning):
    """The ``impact`` point lay outside the solid and was moved to the nearest surface point.

    A class of its own so callers whose impact points are approximate by
    nature (a physics engine's contact points) can filter exactly this one.
    """
