"""Workpiece meshes: loading user files, the bundled catalog, and placing parts in the world."""

from vpdrake.mesh.loading import load_mesh, mesh_sha256, write_obj_with_normals
from vpdrake.mesh.workpieces import (
    Workpiece,
    default_workpiece_name,
    list_workpieces,
    load_workpiece,
    pose_to_matrix,
    workpiece_summary,
)

__all__ = [
    "Workpiece",
    "default_workpiece_name",
    "list_workpieces",
    "load_mesh",
    "load_workpiece",
    "mesh_sha256",
    "pose_to_matrix",
    "workpiece_summary",
    "write_obj_with_normals",
]
