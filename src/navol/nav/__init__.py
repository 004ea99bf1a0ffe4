"""The privileged expert: walkable map, geodesic fields, paths, labels, safety score, sampling.

``WalkableMap.build(scene, level, radius, height)`` -> ``GoalField.compute(wmap, goal)`` ->
``Expert(cfg).query(poses, goals, fields, wmaps)`` -> :class:`ExpertLabels`;
``EpisodeSampler(cfg).sample(wmap, rng, n)`` draws start-goal pairs; ``safety_score`` /
``trajectory_safety`` give the critic's target.
"""

from navol.nav.expert import Expert, ExpertConfig, ExpertLabels, Plan
from navol.nav.goal_field import COSTS, GoalField, GoalFieldConfig
from navol.nav.path import Polylines, geodesic_distance, raw_paths
from navol.nav.postprocess import RAW, PostprocessConfig
from navol.nav.safety import SafetyConfig, safety_score, trajectory_safety
from navol.nav.sampler import Episode, EpisodeSampler, EpisodeSamplerConfig
from navol.nav.walkable import WalkableMap, WalkableMapConfig

__all__ = [
    "WalkableMap", "WalkableMapConfig", "GoalField", "GoalFieldConfig", "geodesic_distance", "COSTS",
    "Expert", "ExpertConfig", "ExpertLabels", "Plan", "PostprocessConfig", "RAW", "Polylines", "raw_paths",
    "SafetyConfig", "safety_score", "trajectory_safety", "Episode", "EpisodeSampler", "EpisodeSamplerConfig",
]
