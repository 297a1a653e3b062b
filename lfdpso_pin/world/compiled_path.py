"""The compiled path of :class:`~lfdpso_pin.collision.CollisionScene`'s fitness queries.

When the robot's collision geometry and every obstacle are primitives (spheres, capsules, cylinders,
boxes, cones) and the joints are 1-dof, the scene's :meth:`~CollisionScene.penetration` (the swarm's
obstacle term) and :meth:`~CollisionScene.penetration_gradient` (both polish phases, their
Gauss-Newton curvature, the goal refinement) run in the compiled kernels of :mod:`lfdpso_pin.kernels`:
one call for a whole batch, against Coal's Python loop per configuration. Every other query of the
scene (``distances``, ``in_collision``, ``path_clear``, ``check_path``: the verdicts on a plan) stays
Coal's. The few (configuration, obstacle) entries the kernels give no value for (a cylinder, box or
cone overlapping another: EPA's depth) are Coal's too, from the scene's own path.

Values: where a distance is analytic (spheres, capsule pairs) the kernels equal Coal's to rounding; the
capsule searches and GJK to 1e-10 m apart (Coal's own GJK tolerance is 1e-6). In penetration a fused
capsule (the Panda's cylinder + two spheres) reports the capsule's depth, a capsule against a box,
cylinder or cone the deepest point of its axis, and a sphere in a cylinder the true (nearer) depth:
the sign is Coal's in every case, the depth a graded penalty as before (``benchmarks/bench_kernels.py``).

``LFDPSO_PIN_KERNELS=0`` in the environment (or ``CollisionScene(..., kernels=False)``,
``scene.with_settings(kernels=False)``) keeps Coal everywhere.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import LfdPsoError
from ..kernels import CompiledGeometry

__all__ = ["CompiledPath", "kernels_by_default"]

_ENV = "LFDPSO_PIN_KERNELS"


def kernels_by_default() -> bool:
    """Whether scenes use the compiled kernels unless told: ``LFDPSO_PIN_KERNELS`` ``1`` (default) or ``0``."""
    value = os.environ.get(_ENV, "1").strip()
    if value not in ("0", "1"):
        raise LfdPsoError(f"{_ENV} must be 0 or 1, got {value!r}")
    return value == "1"


class CompiledPath:
    """A scene's compiled fitness queries, with Coal for what the kernels leave out.

    Parameters
    ----------
    scene : CollisionScene
        Its Coal path answers the entries the kernels give no value for.
    geometry : CompiledGeometry
    """

    def __init__(self, scene, geometry: CompiledGeometry):
        self.scene = scene
        self.geometry = geometry
        # Kernels run on configurations; a scene on the robot's nq (angles converted by the scene).
        self.nq = geometry.nq

    @classmethod
    def build(cls, scene) -> CompiledPath | None:
        """The compiled path of ``scene``, or None when a part of it has no kernel (Coal then)."""
        geometry = CompiledGeometry.build(
            scene.model, scene.geom_model, scene.robot_geometry_ids, scene.obstacle_geometry_ids
        )
        return None if geometry is None else cls(scene, geometry)

    def penetration(self, Qb: np.ndarray) -> np.ndarray:
        """``max(0, r_safe - d)`` (B, O) of configurations ``Qb`` (B, nq)."""
        scene = self.scene
        pen = self.geometry.penetration(Qb, scene.r_safe)
        bad = np.isnan(pen)
        for o in np.flatnonzero(bad.any(axis=0)):
            rows = np.flatnonzero(bad[:, o])
            pen[rows, o] = np.maximum(scene.r_safe - scene.exact.to_obstacle(Qb, rows, o, scene.margin), 0.0)
        return pen

    def penetration_gradient(self, Qb: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """``max(0, margin - d)`` (B, O) and its gradient (B, O, nv), as the scene's Coal path defines them."""
        pen, grad = self.geometry.penetration_gradient(Qb, margin)
        bad = np.isnan(pen)
        rows = np.flatnonzero(bad.any(axis=1))
        if rows.size:
            p_c, g_c = self.scene._coal_penetration_gradient(Qb[rows], margin)
            sub = bad[rows]
            pen[rows] = np.where(sub, p_c, pen[rows])
            grad[rows] = np.where(sub[..., None], g_c, grad[rows])
        return pen, grad
