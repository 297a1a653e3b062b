"""Seeing a plan: the MeshCat viewer and its static pages (the scene, the page, the local server), and
the paper's figures (:mod:`lfdpso_pin.viz.plot`)."""

from .viewer import (
    ADAPTED_COLOR,
    BACKGROUND_BOTTOM,
    BACKGROUND_TOP,
    GHOST_RGBA,
    GOAL_COLOR,
    LFD_COLOR,
    LOCALHOST,
    OBSTACLE_COLOR,
    OBSTACLE_COLORS,
    SCENE_ROOT,
    PlanViewer,
    default_root_transform,
    episode_to_html,
    plan_to_html,
    show_plan,
)

__all__ = [
    "PlanViewer",
    "plan_to_html",
    "episode_to_html",
    "show_plan",
    "default_root_transform",
    "OBSTACLE_COLOR",
    "OBSTACLE_COLORS",
    "GOAL_COLOR",
    "LFD_COLOR",
    "ADAPTED_COLOR",
    "GHOST_RGBA",
    "BACKGROUND_TOP",
    "BACKGROUND_BOTTOM",
    "SCENE_ROOT",
    "LOCALHOST",
]
