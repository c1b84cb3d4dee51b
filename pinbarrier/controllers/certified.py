r"""The barrier law behind the certified safety layer (``docs/theory.md`` §8): ``"certified"``.

The nominal command is the barrier law's (§4.3: the seed's barrier-transformed adaptive
Slotine–Li tracker); :class:`~pinbarrier.safety.filter.SafetyFilter` turns it into the torque whose
acceleration, for every plant of the declared :class:`~pinbarrier.safety.uncertainty.Uncertainty`,
keeps each joint inside its bounds over the whole period (Theorem 2 of §8, under its assumptions:
A2 is measured, not proved). A sample where the filter's interval is empty is counted in
:attr:`CertifiedBarrier.uncertified_samples`; the filter then commands its best effort.
:func:`pinbarrier.certify` says before the run whether that can happen on the desired path.
"""

from __future__ import annotations

from typing import Any

from ..kernels import DDQ_R, V_MINUS, V_PLUS
from ..safety.filter import SafetyFilter
from ..safety.uncertainty import Uncertainty
from .barrier import BarrierLaw
from .base import FloatArray


class CertifiedBarrier(BarrierLaw):
    r""":class:`BarrierLaw` whose torque passes through the certified safety filter.

    Args (besides :class:`BarrierLaw`'s):
        uncertainty: the declared plant set; default :meth:`Uncertainty.for_robot` (its stated defaults).
        safety_filter: a ready filter (e.g. ``certify(...).safety_filter``, whose design is then reused).
        check_drift: the filter it builds also checks Lemma 8's proved drift at each sample
            (:attr:`drift_proved_samples` counts the samples whose guarantee does not rest on Assumption A2).
        quick_path: the filter it builds tries its quick path first (None: :class:`SafetyFilter`'s default, on;
            docs/theory.md §8.5); False: the search.
        quick_floor: that quick path's box floor :math:`\kappa` in [0, 1] (:class:`SafetyFilter`'s ``quick_floor``;
            None: :data:`~pinbarrier.safety.filter.QUICK_FLOOR`).
    """

    name = "certified"

    def __init__(
        self,
        *args: Any,
        uncertainty: Uncertainty | None = None,
        safety_filter: SafetyFilter | None = None,
        check_drift: bool = False,
        quick_path: bool | None = None,
        quick_floor: float | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        if safety_filter is None:
            u = uncertainty if uncertainty is not None else Uncertainty.for_robot(self.robot)
            safety_filter = SafetyFilter(
                self.robot, self.bounds, u, self.control_period, check_drift=check_drift, quick=quick_path,
                quick_floor=quick_floor,
            )  # fmt: skip
        self.safety = safety_filter
        self.uncertified_samples = 0
        self.drift_proved_samples = 0
        self.filtered_samples = 0
        self._clipped = False
        self._prev_certified = False
        # stepped once per period along one motion (a simulation or a robot's loop); False for unrelated states
        self.chain_samples = True

    def _regressor(self, x: tuple[FloatArray, ...], qc: FloatArray) -> FloatArray:
        # one kinematics for the law's regressor and the filter's terms at the measured state (its step takes them)
        rows = self._rows
        Y = self.safety.plant_set.law_terms(x[0], rows[V_PLUS], rows[V_MINUS], rows[DDQ_R], x[1])
        return super()._regressor(x, qc) if Y is None else Y

    def _command(self, Y: FloatArray, theta: FloatArray, aux: float, qc: FloatArray) -> tuple[FloatArray, bool]:
        tau, finite = super()._command(Y, theta, aux, qc)
        if not finite:
            return tau, False
        # the law is stepped once per period: after a certified sample the next one follows it (Lemma 7)
        chained = self.chain_samples and self._prev_certified
        step = self.safety.step(self._x[0], self._x[1], tau_nominal=tau, successor=chained)
        self._prev_certified = step.certified
        self.uncertified_samples += not step.certified
        self.drift_proved_samples += step.drift_proved is True
        self.filtered_samples += step.clipped
        self._clipped = step.clipped
        return step.tau, True  # the filter raises NonFiniteError rather than return a non-finite torque

    def _learns(self) -> bool:
        # no learning while the layer overrides the nominal command (as while the barrier law scales it)
        return super()._learns() and not self._clipped

    def reset(self, theta0: Any = None) -> None:
        super().reset(theta0)
        self.uncertified_samples = self.filtered_samples = self.drift_proved_samples = 0
        self._prev_certified = False
