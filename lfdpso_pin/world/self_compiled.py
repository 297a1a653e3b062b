"""The compiled path of :class:`~lfdpso_pin.world.self_collision.SelfCollision`'s fitness queries.

When every geometry of the checked self pairs is a primitive and the joints are 1-dof, the arm's
penetration into itself and its gradient (``SelfCollision.penetration_gradient``: the swarm's term, both
polish phases and their Gauss-Newton curvature) run in the kernels of :mod:`lfdpso_pin.kernels` for a
whole batch in one call, every body pair of every configuration, instead of distance bounds, a batched
yes/no test and Coal per measured pair. The verdicts (``distances``, ``closest``, ``in_collision``,
``check_path``, ``path_clear``, ``refuse``) stay Coal's, and so does any (configuration, body pair) the
kernels give no depth for (two cylinders, boxes or cones overlapping: EPA's).

A fused capsule (the Panda's cylinder with a sphere on each cap) stands for its three geometries: a body
pair's distance is then the same minimum whenever it is >= 0 (to the kernels' tolerance), and its depth in
penetration the capsule's (see :mod:`lfdpso_pin.kernels.shapes`). The fusion is used only where every
geometry pair of two fused shapes is checked (an SRDF disables links, so it always is); else the shapes are
taken one per geometry.
"""

from __future__ import annotations

import numpy as np

from ..kernels import CompiledGeometry, warm_up

__all__ = ["CompiledSelf"]


class CompiledSelf:
    """A :class:`SelfCollision`'s body pairs as groups of kernel shape pairs.

    Parameters
    ----------
    geometry : CompiledGeometry
        The robot's shapes of the checked pairs (no obstacles).
    groups : list of list of (int, int)
        Per body pair (``SelfCollision.groups``, in order), its pairs of shape indices.
    """

    def __init__(self, geometry: CompiledGeometry, groups):
        self.geometry = geometry
        self.groups = geometry.pair_groups(groups)
        self.n_groups = len(groups)

    @classmethod
    def build(cls, model, geom_model, groups) -> CompiledSelf | None:
        """The compiled self pairs of ``groups`` (lists of indices into ``geom_model.collisionPairs``), or None
        when one of their geometries has no kernel (Coal then). The kernels are compiled (or loaded from numba's
        disk cache) here, not in the first evaluation, which a real-time caller times (the reactive planner)."""
        pairs = [(int(cp.first), int(cp.second)) for cp in geom_model.collisionPairs]
        ids = sorted({i for grp in groups for k in grp for i in pairs[k]})
        for fuse in (True, False):
            geometry = CompiledGeometry.build(model, geom_model, ids, [], fuse=fuse)
            if geometry is None:
                return None
            shape_groups = _shape_groups(geometry, pairs, groups)
            if shape_groups is not None:
                warm_up()
                return cls(geometry, shape_groups)
        return None  # not reached: one shape per geometry always maps

    def distances(self, C: np.ndarray, margin: float | None = None):
        """Exact signed distance (B, G) per configuration ``C`` (B, nq) and body pair, and with a ``margin`` the
        gradient of ``max(0, margin - d)`` in the tangent space (B, G, nv) (else None); NaN where the kernels
        give no depth."""
        return self.geometry.group_distances(C, self.groups, margin)


def _shape_groups(geometry: CompiledGeometry, pairs, groups):
    """Per group, its distinct shape pairs; None when a shape pair would stand for a geometry pair that the
    group does not check (a fused capsule of which only some parts are paired)."""
    owner = {src: s for s, sh in enumerate(geometry.shapes) for src in sh.sources}
    out = []
    for grp in groups:
        checked = {frozenset(pairs[k]) for k in grp}
        shape_pairs = sorted({tuple(sorted((owner[a], owner[b]))) for a, b in (pairs[k] for k in grp)})
        for sa, sb in shape_pairs:
            if sa == sb:
                return None
            parts = (frozenset((a, b)) for a in geometry.shapes[sa].sources for b in geometry.shapes[sb].sources)
            if not all(p in checked for p in parts):
                return None
        out.append(shape_pairs)
    return out
