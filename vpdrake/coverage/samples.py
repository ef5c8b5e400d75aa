"""Area-weighted surface samples of the workpiece (world frame) with normals, areas and regions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

DEFAULT_SPACING_M = 0.004
DEFAULT_REGIONS = 16
TABLE_CONTACT_TOL_M = 0.001


@dataclass(frozen=True)
class SurfaceSamples:
    """n samples of a surface in the world frame.

    points (n, 3) m; normals (n, 3) unit, outward; areas (n,) m^2 each sample stands for (they sum to
    the mesh area); inspectable (n,) False where the face rests on the table; region (n,) int in
    [0, K) grouping nearby inspectable samples (-1 for the rest), the RL observation's coverage regions.
    """

    points: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    inspectable: np.ndarray
    region: np.ndarray
    num_regions: int
    spacing: float

    def __len__(self) -> int:
        return len(self.points)

    @property
    def total_area(self) -> float:
        """Whole mesh area (m^2), bottom included: the seed's normalisation."""
        return float(self.areas.sum())

    @property
    def inspectable_area(self) -> float:
        """Area (m^2) not resting on the table."""
        return float(self.areas[self.inspectable].sum())


def sample_surface(mesh_W: trimesh.Trimesh, spacing: float = DEFAULT_SPACING_M, table_z: float | None = None,
                   num_regions: int = DEFAULT_REGIONS, seed: int = 0) -> SurfaceSamples:
    """Sample a world-frame mesh about one point per spacing^2 of area (systematic, area-weighted).

    Samples sit at equal steps of cumulative face area, so a face gets floor or ceil of
    area/spacing^2 samples and every sample stands for the same area: the sum is exact and the
    variance far below independent random sampling.
    """
    rng = np.random.default_rng(seed)
    face_areas = mesh_W.area_faces
    total = float(face_areas.sum())
    n = max(1, int(round(total / spacing**2)))
    step = total / n
    cum = np.cumsum(face_areas)
    targets = (np.arange(n) + rng.uniform(0.0, 1.0)) * step
    faces = np.minimum(np.searchsorted(cum, targets, side="right"), len(face_areas) - 1)
    # Points inside each triangle from the R2 low-discrepancy sequence (a face's samples are
    # consecutive), folded from the unit square: far more even than independent uniform points.
    g = 1.32471795724474602596
    k = np.arange(n) + rng.integers(0, 1 << 20)
    r1 = np.mod(0.5 + k / g, 1.0)
    r2 = np.mod(0.5 + k / g**2, 1.0)
    fold = r1 + r2 > 1.0
    r1[fold], r2[fold] = 1.0 - r1[fold], 1.0 - r2[fold]
    tri = mesh_W.triangles[faces]
    points = tri[:, 0] + r1[:, None] * (tri[:, 1] - tri[:, 0]) + r2[:, None] * (tri[:, 2] - tri[:, 0])
    normals = mesh_W.face_normals[faces]
    areas = np.full(n, step)
    inspectable = np.ones(n, dtype=bool)
    if table_z is not None:
        face_on_table = (mesh_W.triangles[:, :, 2].max(axis=1) <= table_z + TABLE_CONTACT_TOL_M) & (
            mesh_W.face_normals[:, 2] < -0.9)
        inspectable = ~face_on_table[faces]
    region = assign_regions(points, inspectable, num_regions, seed)
    return SurfaceSamples(points=points, normals=normals, areas=areas, inspectable=inspectable,
                          region=region, num_regions=num_regions, spacing=spacing)


def assign_regions(points: np.ndarray, mask: np.ndarray, k: int, seed: int = 0) -> np.ndarray:
    """Group the masked points into k spatial regions (seeded k-means); -1 for unmasked points."""
    from scipy.cluster.vq import kmeans2

    region = np.full(len(points), -1, dtype=np.int32)
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return region
    k = min(k, len(idx))
    _, labels = kmeans2(points[idx], k, seed=np.random.default_rng(seed), minit="++")
    region[idx] = labels
    return region
