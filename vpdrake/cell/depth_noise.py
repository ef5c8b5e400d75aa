"""Seeded stereo depth noise as a Drake system: sigma grows with depth squared."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from vpdrake.cell.sensor import SensorSpec


class DepthNoise(LeafSystem):
    """Adds N(0, sigma(z)) to every valid pixel of a depth image; the seed is a context parameter.

    Input `depth_in` (ImageDepth32F, m); output `depth_out` (same). Pixels that are 0 (too close)
    or inf (too far) stay as they are. With `enabled=False` the image passes through unchanged.
    """

    def __init__(self, spec: SensorSpec, enabled: bool = True, stream: int = 0) -> None:
        super().__init__()
        self._spec = spec
        self._enabled = enabled
        self._stream = stream
        self._seed_index = self.DeclareNumericParameter(BasicVector([0.0]))
        self.DeclareAbstractInputPort("depth_in", AbstractValue.Make(ImageDepth32F()))
        self.DeclareAbstractOutputPort("depth_out", lambda: AbstractValue.Make(ImageDepth32F()), self._CalcDepth)

    def set_seed(self, context: Context, seed: int) -> None:
        """Choose the noise realisation (the same seed gives the same image)."""
        context.get_mutable_numeric_parameter(self._seed_index).SetAtIndex(0, float(seed))

    def _CalcDepth(self, context: Context, output: AbstractValue) -> None:
        image = self.get_input_port(0).Eval(context)
        out = output.get_mutable_value()
        out.resize(image.width(), image.height())
        z = np.array(image.data, copy=True)
        if self._enabled:
            seed = int(context.get_numeric_parameter(self._seed_index).GetAtIndex(0))
            rng = np.random.default_rng([seed, self._stream])
            valid = np.isfinite(z) & (z > 0)
            z[valid] += (rng.standard_normal(int(valid.sum())) * self._spec.depth_sigma(z[valid])).astype(np.float32)
        out.mutable_data[:] = z
