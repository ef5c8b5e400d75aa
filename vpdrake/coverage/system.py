"""The coverage system: keeps the covered samples as state and scores each measurement."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State, UnrestrictedUpdateEvent
from pydrake.systems.sensors import ImageDepth32F

from vpdrake.coverage.metrics import COVERAGE_KEYS, AreaBasis
from vpdrake.coverage.visibility import measured_mask
from vpdrake.cell.sensor import SensorSpec


class CoverageSystem(LeafSystem):
    """Accumulates the surface the sensor measures.

    Inputs: `depth_image_{i}` (ImageDepth32F) and `camera_pose_{i}` (RigidTransform X_WC) per camera.
    State: the covered-sample mask (abstract) and the last gain.
    Outputs: `gain` (1: newly covered inspectable area / inspectable area), `coverage` (4: reachable,
    measurable, inspectable, total_area fractions), `region_coverage` (K: covered fraction of each
    surface region, the compact coverage state an RL agent observes).
    A measurement happens at every `period` seconds of simulated time (periodic update at t = 0,
    period, ...), or on demand with `measure(context)`.
    """

    def __init__(self, basis: AreaBasis, spec: SensorSpec, image_spec: SensorSpec | None = None,
                 num_cameras: int = 2, period: float = 1.0, with_valid_input: bool = False) -> None:
        super().__init__()
        self._basis = basis
        self._spec = spec
        self._image_spec = image_spec or spec
        samples = basis.samples
        self._num_cameras = num_cameras
        for i in range(num_cameras):
            self.DeclareAbstractInputPort(f"depth_image_{i}", AbstractValue.Make(ImageDepth32F()))
            self.DeclareAbstractInputPort(f"camera_pose_{i}", AbstractValue.Make(RigidTransform()))
        # Optional `valid` input (1): a measurement is skipped when it is 0 (e.g. an unreachable view).
        self._valid = self.DeclareVectorInputPort("valid", 1) if with_valid_input else None
        self._covered = self.DeclareAbstractState(AbstractValue.Make(np.zeros(len(samples), dtype=bool)))
        self._gain = self.DeclareDiscreteState(1)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._Update)
        self.DeclareForcedUnrestrictedUpdateEvent(self._Update)
        self.DeclareVectorOutputPort("gain", 1, self._CalcGain, {self.xd_ticket()})
        self.DeclareVectorOutputPort("coverage", len(COVERAGE_KEYS), self._CalcCoverage, {self.xa_ticket()})
        k = samples.num_regions
        region = samples.region
        self._region_area = np.array([samples.areas[region == r].sum() for r in range(k)])
        self.DeclareVectorOutputPort("region_coverage", k, self._CalcRegions, {self.xa_ticket()})

    @property
    def region_areas(self) -> np.ndarray:
        """Area (K,) of each surface region's samples."""
        return self._region_area

    def measured(self, context: Context) -> np.ndarray:
        """Samples (n,) the current inputs measure."""
        depths, poses = [], []
        for i in range(self._num_cameras):
            depths.append(self.GetInputPort(f"depth_image_{i}").Eval(context).data[:, :, 0])
            poses.append(self.GetInputPort(f"camera_pose_{i}").Eval(context).GetAsMatrix4())
        return measured_mask(self._basis.samples, poses, depths, self._spec, self._image_spec)

    def _Update(self, context: Context, state: State) -> None:
        covered = context.get_abstract_state(self._covered).get_value()
        if self._valid is not None and self._valid.Eval(context)[0] < 0.5:
            state.get_mutable_discrete_state(self._gain).SetAtIndex(0, 0.0)
            return
        new = self.measured(context) & ~covered & self._basis.samples.inspectable
        samples = self._basis.samples
        state.get_mutable_abstract_state(self._covered).set_value(covered | new)
        gain = samples.areas[new].sum() / samples.inspectable_area if samples.inspectable_area else 0.0
        state.get_mutable_discrete_state(self._gain).SetAtIndex(0, gain)

    def measure(self, context: Context) -> float:
        """Take one measurement now (outside a simulation); returns the step's gain."""
        state = context.get_mutable_state()
        self.CalcForcedUnrestrictedUpdate(context, state)
        return float(context.get_discrete_state(self._gain).GetAtIndex(0))

    def reset(self, context: Context) -> None:
        """Forget everything covered (start of an episode)."""
        context.get_mutable_abstract_state(self._covered).set_value(np.zeros(len(self._basis.samples), dtype=bool))
        context.get_mutable_discrete_state(self._gain).SetAtIndex(0, 0.0)

    def covered(self, context: Context) -> np.ndarray:
        """The covered-sample mask (n,) in `context`."""
        return context.get_abstract_state(self._covered).get_value()

    def _CalcGain(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._gain).GetAtIndex(0))

    def _CalcCoverage(self, context: Context, output: BasicVector) -> None:
        cov = self._basis.coverage(self.covered(context))
        output.SetFromVector([cov[k] for k in COVERAGE_KEYS])

    def _CalcRegions(self, context: Context, output: BasicVector) -> None:
        samples = self._basis.samples
        covered = self.covered(context)
        num = np.bincount(samples.region[covered & (samples.region >= 0)],
                          weights=samples.areas[covered & (samples.region >= 0)], minlength=samples.num_regions).astype(float)
        frac = np.divide(num, self._region_area, out=np.zeros_like(num), where=self._region_area > 0)
        # A region's samples summed in another order can exceed its area by a rounding error.
        output.SetFromVector(np.minimum(frac, 1.0))
