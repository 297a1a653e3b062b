"""Compiled collision kernels: a whole batch of configurations' distances and gradients in one call.

For robots and obstacles made of primitives (spheres, capsules, cylinders, boxes, cones), forward
kinematics of the primitives, their signed distances (Coal's convention) and the gradient of the
penetration through the joint Jacobian run in numba-compiled code over a batch (swarm x waypoints x
sub-steps) at once. Coal and Pinocchio stay the reference: the tests compare every kernel with them,
and the planner's verdicts on a plan are Coal's.

numba is imported when a kernel is first used, never by ``import lfdpso_pin``; the compiled code is
cached on disk (``numba.njit(cache=True)``), and :func:`warm_up` compiles it ahead of time.
"""

from .geometry import CompiledGeometry, warm_up
from .shapes import KIND_NAMES, PAIRS, pair_supported, shape_of

__all__ = ["CompiledGeometry", "warm_up", "shape_of", "pair_supported", "PAIRS", "KIND_NAMES"]
