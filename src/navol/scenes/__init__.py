"""Triangle-mesh scenes: the Scene type, builders, procedural generator, importers,
repair, compound stacking and appearance randomisation."""

from navol.scenes.builder import MeshBuilder, box_mesh, cylinder_mesh
from navol.scenes.scene import Level, Material, Scene

__all__ = ["Scene", "Material", "Level", "MeshBuilder", "box_mesh", "cylinder_mesh"]
