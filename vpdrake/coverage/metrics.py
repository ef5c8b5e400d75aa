"""Coverage figures: covered area over the reachable, measurable, inspectable and whole surface."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vpdrake.coverage.samples import SurfaceSamples

COVERAGE_KEYS = ("reachable", "measurable", "inspectable", "total_area")


def normalisation_mask(samples: SurfaceSamples, normalisation: str) -> np.ndarray:
    """The samples (n,) a normalisation counts: "inspectable" (ours) or "total_area" (the seed's: all)."""
    if normalisation == "inspectable":
        return samples.inspectable
    if normalisation == "total_area":
        return np.ones(len(samples), dtype=bool)
    raise ValueError(f"normalisation must be 'inspectable' or 'total_area', not {normalisation!r}")


@dataclass(frozen=True)
class AreaBasis:
    """The areas coverage is normalised by, as sample masks (n,).

    inspectable: not resting on the table. measurable: seen by some pose of the dense reference set,
    sensor alone. reachable: seen by some reachable, collision-free pose (robot rendered).
    """

    samples: SurfaceSamples
    measurable: np.ndarray
    reachable: np.ndarray

    def areas_m2(self) -> dict[str, float]:
        """Area (m^2) of each normalisation."""
        a = self.samples.areas
        return {"reachable": float(a[self.reachable].sum()), "measurable": float(a[self.measurable].sum()),
                "inspectable": self.samples.inspectable_area, "total_area": self.samples.total_area}

    def coverage(self, covered: np.ndarray) -> dict[str, float]:
        """Fractions of each area that `covered` (n,) bool covers; total_area is the seed's normalisation."""
        a = self.samples.areas
        denom = self.areas_m2()
        masks = {"reachable": self.reachable, "measurable": self.measurable,
                 "inspectable": self.samples.inspectable, "total_area": np.ones(len(a), dtype=bool)}
        return {k: float(a[covered & masks[k]].sum() / denom[k]) if denom[k] > 0 else 0.0 for k in COVERAGE_KEYS}
