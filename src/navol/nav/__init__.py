"""The privileged expert: walkable map, geodesic fields, paths, labels, safety score, sampling."""

from navol.nav.goal_field import COSTS, GoalField, GoalFieldConfig, geodesic_distance
from navol.nav.walkable import WalkableMap, WalkableMapConfig

__all__ = ["WalkableMap", "WalkableMapConfig", "GoalField", "GoalFieldConfig", "geodesic_distance", "COSTS"]
