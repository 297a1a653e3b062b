"""Optimizing the modification of the LfD trajectory: the fitness terms of eq. (9)-(14), the raw and RBF
modifications, the swarms (Algorithm 1, eq. 6), the gradient polish and the global search of hard scenes."""

from .fitness import Fitness, paper_fitness
from .polish import polish
from .search import global_search
from .swarm import PSO, GaussianSwarm

__all__ = ["Fitness", "paper_fitness", "PSO", "GaussianSwarm", "polish", "global_search"]
