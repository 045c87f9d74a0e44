"""fracture.topology: half-edge pairing, components, signed volumes (moved out of fracture.prepare)."""
import numpy as np
import trimesh

from fracture import prepare
from fracture.topology import components, edge_topology, signed_volumes


def test_prepare_reexports_the_same_functions():
    assert prepare.edge_topology is edge_topology and prepare.signed_volumes is signed_volumes
    assert prepare._components is components


def test_pairing_components_and_volumes():
    a = trimesh.creation.box()
    b = trimesh.creation.box().apply_translation([3, 0, 0])
    v = np.vstack([a.vertices, b.vertices])
    f = np.vstack([a.faces, b.faces + 8])
    key, nb, closed, consistent = edge_topology(f, len(v))
    assert closed and consistent and (nb >= 0).all() and (nb[nb] == np.arange(len(nb))).all()
    n, lab = components(nb, len(f))
    assert n == 2 and (lab[:12] == lab[0]).all() and (lab[12:] != lab[0]).all()
    np.testing.assert_allclose(signed_volumes(v, f, lab, 2), [1.0, 1.0])
    # an open box: unpaired half-edges, not closed; its missing face splits nothing
    key, nb, closed, consistent = edge_topology(f[1:12], len(v))
    assert not closed and not consistent and (nb < 0).sum() == 3
    # reversed faces: closed but inconsistent
    g = f[:12].copy()
    g[0] = g[0, ::-1]
    assert edge_topology(g, len(v))[2:] == (True, False)


def test_weld_meshgl_gives_a_closed_indexed_mesh():
    import manifold3d as m3

    from fracture.topology import weld_meshgl

    g = m3.Manifold.cube((1.0, 2.0, 3.0)).to_mesh64()
    vp, tri, rep, used, compact = weld_meshgl(g)
    faces = compact[rep[tri]]
    assert used.sum() == 8 and faces.shape == (12, 3) and faces.max() == 7
    _, _, _, consistent = edge_topology(faces, 8)
    assert consistent
    np.testing.assert_allclose(np.sort(vp[used][:, :3], axis=0)[[0, -1]], [[0, 0, 0], [1, 2, 3]])
