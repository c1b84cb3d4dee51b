r"""The certificate before the run: can the bounds be guaranteed for every plant of the declared set?

``certify`` answers before anything runs (``docs/theory.md`` §8.6). Each failed check is a
:class:`Finding` naming the joint, the time (for checks along the desired motion), the number and its
bound, why it matters and what would pass. Checks, and what each one is:

1. **bounds** — every bound inside the URDF limits (unless ``allow_wider_bounds``), velocity bounds finite.
2. **holding** (a *bound*, not a sample): the heaviest plant holds itself against gravity everywhere:
   :math:`\bar g_i \le (1 - \mu)\,\tau_{\max,i}` with :math:`\bar g_i` the smaller of Proposition 6 (lever arms
   by the triangle inequality, any arm) and Proposition 7 (the carried first moment's distance from the axis, built
   from the leaves, revolute arms): :mod:`.holding`. On failure a search tells whether a plant of the set needs more
   (no bound can pass) or the bounds are what refuse it.
3. **braking** (design sample): the braking margin :math:`\min(c A_j - \varepsilon_j) > 0` on every joint over the
   design states (:func:`~pinbarrier.safety.design.choose_design`), so that :math:`b_j > 0` exists.
4. **start**: the true start (within the sensor errors of ``q0, dq0``) is inside the bounds and viable for
   :math:`b`, and the filter's interval is not empty there (Theorem 1 applies to the first sample).
5. **path** (sampled every ``check_every`` s): the filter's interval is not empty at the desired states.
   Where the desired acceleration lies outside it the layer will slow the arm: reported as a note, not a failure.

What the certificate does not establish: that the interval stays non-empty at every state the closed
loop visits (recursive feasibility); checks 3 and 5 sample it, and the filter checks it online (§8.7).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..bounds import JointBounds
from ..errors import BoundsError, ConfigError, NotCertifiedError
from .design import UNLIMITED_ACCEL, Design
from .filter import SafetyFilter
from .holding import bisect_down, holding_bound, holding_need, largest_payload, payload_held
from .uncertainty import Uncertainty, moving_mass
from .viability import viable

if TYPE_CHECKING:
    from ..robot import Robot

FloatArray = NDArray[np.float64]


class Finding(NamedTuple):
    check: str  # "bounds", "holding", "braking", "start", "path"
    joint: str
    time: float | None
    value: float
    bound: float
    message: str
    remedy: str

    def __str__(self) -> str:
        when = "" if self.time is None else f" at t = {self.time:.3f} s"
        return f"[{self.check}] joint {self.joint!r}{when}: {self.message}; remedy: {self.remedy}"


class Certificate(NamedTuple):
    ok: bool
    findings: tuple[Finding, ...]
    notes: tuple[str, ...]
    holding: FloatArray  # \bar g_i, the gravity bound per joint (N·m); NaN if the bounds check stopped the checks
    design: Design | None
    safety_filter: SafetyFilter | None
    elapsed: float  # s
    # which cause refused a failed check, for scripts (the notes say it in words): "holding: arm" (a plant of the set
    # needs more than the room), "holding: bounds", "braking: bounds" (a braking box exists with sampled plants'
    # exact errors), "braking: box" (none does, yet one torque per design state brakes every joint), "braking: arm"
    causes: tuple[str, ...] = ()

    def as_dict(self, joint_names: Sequence[str] | None = None) -> dict[str, Any]:
        """The certificate as plain JSON-ready data: verdict, every finding (numbers, message, remedy), the notes,
        the holding bound and the design's braking deceleration per joint (named if ``joint_names`` is given)."""

        def num(x: float | None) -> float | str | None:  # JSON has no inf or NaN: they become strings
            return x if x is None or np.isfinite(x) else str(x)

        def per_joint(values: ArrayLike) -> list[Any] | dict[str, Any]:
            v = [num(float(x)) for x in np.asarray(values, dtype=float)]
            return v if joint_names is None else dict(zip(joint_names, v, strict=True))

        return {
            "certified": bool(self.ok),
            "findings": [
                {**f._asdict(), "time": num(f.time), "value": num(f.value), "bound": num(f.bound)}
                for f in self.findings
            ],
            "notes": list(self.notes),
            "holding_bound": per_joint(self.holding),
            "braking_deceleration": None if self.design is None else per_joint(self.design.brake),
            "causes": list(self.causes),
            "elapsed_s": self.elapsed,
        }

    def format(self, per_check: int = 2) -> str:
        """The verdict, then per check (in the order found) its first ``per_check`` findings in full and the
        joints of the rest (a failed braking check makes every later check fail on many joints; ``findings``
        keeps them all), then the notes (remedies included)."""
        head = "CERTIFIED" if self.ok else "NOT CERTIFIED"
        lines = [f"{head} ({self.elapsed:.2f} s)"]
        groups: dict[str, list[Finding]] = {}
        for f in self.findings:
            groups.setdefault(f.check, []).append(f)
        for check, fs in groups.items():
            lines += [f"  {f}" for f in fs[:per_check]]
            if len(fs) > per_check:
                rest = ", ".join(dict.fromkeys(repr(f.joint) for f in fs[per_check:]))
                lines.append(f"  [{check}] and {len(fs) - per_check} more like these, on {rest} (all in .findings)")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def certify(
    robot: Robot,
    bounds: JointBounds | None,
    uncertainty: Uncertainty,
    desired: Callable[[float], tuple[FloatArray, FloatArray, FloatArray]],
    q0: ArrayLike,
    dq0: ArrayLike,
    control_period: float,
    *,
    duration: float = 5.0,
    check_every: float = 0.05,
    allow_wider_bounds: bool = False,
    effort_margin: float = 0.1,
    design: Design | None = None,
    remedies: bool = True,
    check_drift: bool = False,
    quick_path: bool | None = None,
    quick_floor: float | None = None,
) -> Certificate:
    """Certificate of a run (see the module docstring); ``design`` reuses the constants of an earlier filter;
    ``quick_path``: whether the filter (the certificate's and the run's) tries the quick path first
    (:class:`~.filter.SafetyFilter`'s ``quick``, None its default; docs/theory.md §8.5), on the box of
    ``quick_floor`` (None: :data:`~.filter.QUICK_FLOOR`)."""
    t_start = time.perf_counter()
    bounds = bounds if bounds is not None else JointBounds.from_robot(robot)
    names = robot.joint_names
    findings: list[Finding] = []
    notes: list[str] = []
    causes: list[str] = []
    u = uncertainty
    # 1. bounds
    if not allow_wider_bounds:
        for j, which, value, limit in bounds.wider_than(robot):
            findings.append(
                Finding("bounds", names[j], None, abs(value - limit), 0.0,
                        f"{which} bound {value:.4g} is wider than the URDF's {limit:.4g}",
                        "narrow it to the URDF limit, or pass allow_wider_bounds=True (--allow-wider-bounds)")
            )  # fmt: skip
    unbounded = [
        j for j in range(robot.nv) if not (np.isfinite(bounds.dq_lower[j]) and np.isfinite(bounds.dq_upper[j]))
    ]
    for j in unbounded:  # every such joint named at once, before anything is computed
        findings.append(
            Finding("bounds", names[j], None, float("inf"), 0.0,
                    "has no finite velocity bound; the safety layer needs one",
                    f"give it one: velocity = ... under [joints.{names[j]}] in the config (--config), or "
                    "<limit velocity> in the URDF, or finite dq_lower and dq_upper in the JointBounds you pass")
        )  # fmt: skip
    if unbounded:
        nothing = np.full(robot.nv, np.nan)  # not computed: the checks stop at the bounds
        return Certificate(False, tuple(findings), (), nothing, None, None, time.perf_counter() - t_start)
    # 2. holding
    gbar = holding_bound(robot, u)
    eff = robot.effort_limit
    rooms = (1.0 - effort_margin) * eff
    refused = bool((gbar > rooms).any())  # the remedy's numbers only then (each bound takes up to 0.1 s)
    links = holding_bound(robot, replace(u, payload_mass=0.0)) if refused else gbar
    m_ok = largest_payload(robot, u, rooms) if refused else u.payload_mass  # rounded down: it passes
    for j in range(robot.nv):
        room = rooms[j]
        if gbar[j] > room:
            fix = (
                f"declare a payload of at most {m_ok:.3g} kg, or a smaller upper scale, or a stronger actuator"
                if links[j] <= room
                else f"a smaller upper scale or a stronger actuator (the links alone may need {links[j]:.4g} N·m)"
            )
            findings.append(
                Finding("holding", names[j], None, float(gbar[j]), float(room),
                        f"the heaviest plant may need {gbar[j]:.4g} N·m to hold itself against gravity (Propositions 6–7), "
                        f"more than {1 - effort_margin:.0%} of the effort limit {eff[j]:.4g}", fix)
            )  # fmt: skip
    if remedies and any(f.check == "holding" for f in findings):
        found = _holding_cause(robot, bounds, u, rooms, gbar)
        if found:
            causes.append(found[0])
            notes.append(found[1])
    # 3. braking (design)
    sf = SafetyFilter(
        robot, bounds, u, control_period, design=design, check_drift=check_drift, quick=quick_path,
        quick_floor=quick_floor,
    )  # fmt: skip
    d = sf.design
    unlimited = [names[j] for j in range(robot.nv) if not np.isfinite(eff[j])]
    for j in range(robot.nv):
        if not d.margin[j] > 0:
            box = (
                (f"the design's acceleration box (no effort limit: its scale is a choice, {UNLIMITED_ACCEL:g} rad/s²)")
                if not np.isfinite(eff[j])
                else "the effort-feasible acceleration"
            )
            findings.append(
                Finding("braking", names[j], None, float(d.margin[j]), 0.0,
                        f"over the design states the acceleration error bound exceeds {box} by "
                        f"{-d.margin[j]:.4g} rad/s² (no braking deceleration b > 0 is left)",
                        "see the remedies below (smaller payload, narrower scale range, lower velocity bounds, smaller push)")
            )  # fmt: skip
    if d.one_torque.any():  # the second route (one torque certified by Lemma 10, §8.5) set those states' margins
        notes.append(
            f"at {int(d.one_torque.sum())} of {len(d.one_torque)} design states the braking margin is one torque's, "
            "certified for every plant of the set (Lemma 10, the layer's second route): no box of commands brakes "
            "every joint there; the filter takes that route at the samples its box does not certify"
        )
    if unlimited:  # Proposition 5 cannot bound their torque, and the box the design searches has no actuator behind it
        notes.append(
            f"{', '.join(map(repr, unlimited))} {'has' if len(unlimited) == 1 else 'have'} no effort limit (the URDF's "
            f"<limit effort> is missing or 0): the design takes an acceleration scale of {UNLIMITED_ACCEL:g} rad/s² "
            "there, and no torque is bounded; give the actuators' effort limits for a certificate about the real arm"
        )
    # 4. start
    q0, dq0 = np.asarray(q0, dtype=float), np.asarray(dq0, dtype=float)
    eq, ev = u.q_error, u.dq_error
    if u.variable_timing:  # the next sample may come at any instant: the true start must be viable with the filter's
        ev = ev + sf.velocity_pad  # velocity pad (Lemma 4c, Theorem 3)
    holds = np.ones(robot.nv, dtype=bool)
    for sq in (-1, 1):  # every corner of the sensor box
        for sv in (-1, 1):
            holds &= viable(
                q0 + sq * eq, dq0 + sv * ev, bounds.q_lower, bounds.q_upper, bounds.dq_lower, bounds.dq_upper, sf.b
            )

    def _of_margin(j: int) -> str:
        m = d.margin[j]
        where = f"the braking margin {m:.3g} rad/s² the declared set leaves over the design states"
        return f"b is {sf.b[j] / m:.0%} of {where}" if m > 0 else f"no braking is left: {where}"

    for j in map(int, np.flatnonzero(~holds)):
        # the deceleration this start needs: v²/(2d) toward the bound it moves to, at the worst sensor corner
        v = abs(dq0[j]) + ev[j]
        dist = (bounds.q_upper[j] - q0[j] if dq0[j] >= 0 else q0[j] - bounds.q_lower[j]) - eq[j]
        need = v**2 / (2.0 * dist) if dist > 0 else float("inf")
        findings.append(
            Finding("start", names[j], 0.0, float(need), float(sf.b[j]),
                    f"the start q = {q0[j]:.4g}, dq = {dq0[j]:.4g} (± sensor error) is outside the bounds or cannot "
                    f"stop inside the range at b = {sf.b[j]:.3g} rad/s² (it needs {need:.3g} rad/s²; {_of_margin(j)})",
                    "start at rest further inside the bounds, or declare a smaller uncertainty (payload, push, scale "
                    "range) so that more braking is left")
        )  # fmt: skip
    st = sf.step(q0, dq0, np.zeros(robot.nv), None)
    if not st.certified:
        for j in map(int, np.flatnonzero(st.box.empty | ~np.isfinite(st.epsilon))):
            findings.append(
                Finding("start", names[j], 0.0, float(st.box.lower[j]), float(st.box.upper[j]),
                        "the filter's admissible acceleration interval is empty at the start",
                        "start at rest further inside the bounds, or reduce the declared uncertainty")
            )  # fmt: skip
    # 5. path
    slowed = proved = 0
    n_s = max(1, int(round(duration / check_every)))
    reported: set[str] = set()
    for k in range(n_s + 1):
        t = k * duration / n_s
        q_d, dq_d, ddq_d = desired(t)
        try:
            bounds.check(q_d, dq_d, "desired trajectory", t)
        except BoundsError as exc:
            findings.append(
                Finding("path", "-", t, float("nan"), float("nan"), str(exc), "keep the desired motion inside")
            )
            break
        st = sf.step(q_d, dq_d, ddq_d, None)
        if not st.certified:
            for j in map(int, np.flatnonzero(st.box.empty)):
                if names[j] not in reported:
                    reported.add(names[j])
                    findings.append(
                        Finding("path", names[j], t, float(st.box.lower[j]), float(st.box.upper[j]),
                                f"the filter's interval is empty at the desired state (q = {q_d[j]:.4g}, dq = {dq_d[j]:.4g})",
                                "lower the velocity bound or the desired speed near this point, or reduce the uncertainty")
                    )  # fmt: skip
        slowed += st.clipped
        proved += st.drift_proved is True
    if slowed:
        notes.append(f"the layer will slow the desired motion at {slowed} of {n_s + 1} checked instants")
    if check_drift:
        notes.append(f"the drift is proved (Lemma 8) at {proved} of {n_s + 1} checked instants; elsewhere it rests on "
                     "Assumption A2")  # fmt: skip
    ok = not findings
    if not ok and remedies and any(f.check == "braking" for f in findings):
        cause, note = _braking_cause(sf)
        causes.append(cause)
        notes.append(note)
        notes.extend(_remedies(robot, bounds, u, control_period))
    if not ok and remedies and u.variable_timing and all(f.check in ("braking", "start", "path") for f in findings):
        # the declared timing may be what leaves too little braking (a longer horizon, a larger drift): the largest
        # fraction of it with which this whole certificate passes
        for f in (0.5, 0.25, 0.0):
            uu = replace(u, late=f * u.late, delay=f * u.delay)
            again = certify(robot, bounds, uu, desired, q0, dq0, control_period, duration=duration,
                            check_every=check_every, allow_wider_bounds=allow_wider_bounds,
                            effort_margin=effort_margin, remedies=False, check_drift=check_drift,
                            quick_path=quick_path, quick_floor=quick_floor)  # fmt: skip
            if again.ok:
                notes.append(f"a loop with samples at most {uu.late:.3g} s late and torques delayed at most "
                             f"{uu.delay:.3g} s would pass this certificate")  # fmt: skip
                break
    return Certificate(ok, tuple(findings), tuple(notes), gbar, d, sf, time.perf_counter() - t_start, tuple(causes))


def require_certificate(
    robot: Robot,
    bounds: JointBounds | None,
    uncertainty: Uncertainty,
    desired: Callable[[float], tuple[FloatArray, FloatArray, FloatArray]],
    q0: ArrayLike,
    dq0: ArrayLike,
    control_period: float,
    *,
    allow_uncertified: bool = False,
    **kwargs: object,
) -> Certificate:
    """:func:`certify`, raising :class:`~pinbarrier.errors.NotCertifiedError` (with every finding and remedy) when the
    run cannot be certified, unless ``allow_uncertified`` — what :func:`pinbarrier.track` is meant to call."""
    cert = certify(robot, bounds, uncertainty, desired, q0, dq0, control_period, **kwargs)  # type: ignore[arg-type]
    if not cert.ok and not allow_uncertified:
        raise NotCertifiedError(
            f"the run cannot be certified for the declared uncertainty:\n{cert.format()}\n"
            "reduce the uncertainty or the speed as the remedies say, or opt out explicitly (allow_uncertified=True)"
        )
    return cert


class PayloadSearch(NamedTuple):
    """:func:`largest_certified_payload`: the payload found and its certificate."""

    payload_mass: float  # kg; 0 with a failed certificate if even no payload is certified
    fraction: float  # of the moving mass
    certificate: Certificate  # of the declared set with this payload (remedies not searched)
    upto: float  # the top of the searched range (kg)


def largest_certified_payload(
    robot: Robot,
    bounds: JointBounds | None,
    uncertainty: Uncertainty,
    desired: Callable[[float], tuple[FloatArray, FloatArray, FloatArray]],
    q0: ArrayLike,
    dq0: ArrayLike,
    control_period: float,
    *,
    upto: float | None = None,
    **kwargs: Any,
) -> PayloadSearch:
    """The largest payload mass, in ``[0, upto]`` (default: the declared one, or the moving mass if none is
    declared), with which the whole certificate of this run passes, every other part of the declared set as given:
    bisection to 3 significant digits (about 15 certificates). The braking margin is not monotone in the payload
    (docs/theory.md §8.6), so this is the largest found, not a proved largest; its certificate passed."""
    if upto is None:
        upto = uncertainty.payload_mass if uncertainty.payload_mass > 0 else moving_mass(robot)
    if not (np.isfinite(upto) and upto >= 0):
        raise ConfigError(f"upto must be a finite payload mass >= 0 kg, got {upto}")
    certs: dict[float, Certificate] = {}
    options = {**kwargs, "remedies": False}  # each certificate's own remedies would cost more than the search

    def passes(m: float) -> bool:
        certs[m] = certify(robot, bounds, replace(uncertainty, payload_mass=m), desired, q0, dq0, control_period,
                           **options)  # fmt: skip
        return certs[m].ok

    mass = moving_mass(robot)
    if passes(upto):
        return PayloadSearch(upto, upto / mass, certs[upto], upto)
    if upto == 0 or not passes(0.0):
        return PayloadSearch(0.0, 0.0, certs[0.0], upto)
    m = bisect_down(passes, 0.0, upto, monotone=False)  # 0.0 (evaluated above) or a value it evaluated
    return PayloadSearch(m, m / mass, certs[m], upto)


def _holding_cause(
    robot: Robot, bounds: JointBounds, u: Uncertainty, rooms: FloatArray, gbar: FloatArray
) -> tuple[str, str] | None:
    """Which cause failed the holding check (:func:`~.holding.holding_need`, a search whose needs are exact): a
    plant of the set that needs more than the room (no bound can pass), or only the bounds' conservatism."""
    hn = holding_need(robot, u, bounds)
    if hn is None:
        return None
    names = robot.joint_names
    failed = [j for j in range(robot.nv) if gbar[j] > rooms[j]]
    over = [j for j in failed if hn.need[j] > rooms[j]]
    if over:
        j = over[0]
        cap = payload_held(hn, rooms)
        cap_txt = (
            f"; no declared payload above {cap:.3g} kg can pass" if np.isfinite(cap) and cap < u.payload_mass else ""
        )
        return "holding: arm", (
            f"no bound can pass the holding check for this set: a plant of the set needs {hn.need[j]:.4g} N·m at joint "
            f"{names[j]!r} to hold itself at q = {np.array2string(hn.q[j], precision=3, separator=', ')} (computed "
            f"exactly there), more than its room {rooms[j]:.4g} N·m{cap_txt}"
        )
    found = ", ".join(f"{names[j]!r} {hn.need[j]:.4g} of {rooms[j]:.4g} N·m (bound {gbar[j]:.4g})" for j in failed)
    return "holding: bounds", (
        f"the largest holding torque a search found for a plant of the set is within the room on every refused joint "
        f"({found}): the bounds (Propositions 6–7, which hold at every configuration and ignore the joints' ranges) "
        "may be what refuses this set, not the arm (a search, not a bound: it may have missed a configuration that "
        "needs more)"
    )


def _braking_cause(sf: SafetyFilter, plants: int = 200) -> tuple[str, str]:
    """Which cause failed the braking check, from the sampled plants' exact errors (:mod:`.sampled`): the bounds'
    conservatism (a braking box exists), the check's box itself (no box, but one torque per design state brakes every
    joint: :func:`~.sampled.one_torque_braking`), or the arm at its effort limits (not even one torque does)."""
    from .sampled import one_torque_braking, sampled_braking

    (x,) = sampled_braking(sf.plant_set, sf.bounds, plants)
    names = sf.robot.joint_names
    if x.leaves:
        box = (
            f"no bound can pass the braking check for this set: with the errors of {plants} sampled plants computed "
            f"exactly (not bounded), no braking box within the effort limits exists at {x.leaves} of {x.states} "
            f"design states (the first is state {x.state}, where joint {names[x.joint]!r} runs out of effort)"
        )
        one = one_torque_braking(sf.plant_set, sf.bounds, plants)
        if one.braked < one.states:
            return "braking: arm", (
                f"{box}; nor does any torque within the effort limits decelerate every joint against its velocity on "
                f"every sampled plant at {one.states - one.braked} of them (at state {one.state} the best common "
                f"deceleration is {one.deceleration:.3g} rad/s²): no layer that must be able to stop every joint at "
                "once from every state of the bounds can pass this set; declare a smaller payload or scale range, or "
                "the real arm's rotor inertia (armature)"
            )
        return "braking: box", (
            f"{box}; yet at every design state one torque within the effort limits decelerates every joint against "
            f"its velocity on every sampled plant (by at least {one.deceleration:.3g} rad/s²): the limit is the check's "
            "box (every command of one box, each joint braking both ways), not the arm; with this layer, declare a "
            "smaller payload or scale range, lower velocity bounds, or the real arm's rotor inertia (armature)"
        )
    share = (  # (a share of an effort limit means nothing on an arm that declares none)
        f" (using up to {x.effort_share:.0%} of an effort limit)" if np.isfinite(sf.robot.effort_limit).any() else ""
    )
    return "braking: bounds", (
        f"with the errors of {plants} sampled plants computed exactly (not bounded), a braking box exists at every "
        f"design state{share}: the bounds' conservatism fails this set, not the arm"
    )


def _remedies(robot: Robot, bounds: JointBounds, u: Uncertainty, T: float) -> list[str]:
    """Largest changes of one knob at a time that give positive braking margins (design only)."""
    from .design import choose_design
    from .plant_set import PlantSet

    def passes(b: JointBounds, uu: Uncertainty) -> bool:
        return bool((choose_design(PlantSet(robot, uu), b, uu.horizon(T)).margin > 0).all())  # as SafetyFilter

    out = []
    for f in (0.7, 0.5, 0.35, 0.25):
        b2 = JointBounds(bounds.q_lower, bounds.q_upper, f * bounds.dq_lower, f * bounds.dq_upper, bounds.joint_names)
        if passes(b2, u):
            out.append(f"velocity bounds × {f} would pass the braking check")
            break
    if u.payload_mass > 0 and passes(bounds, replace(u, payload_mass=0.0)):

        def carries(m: float) -> bool:
            return passes(bounds, replace(u, payload_mass=m))

        # a remedy to 2 digits, the bracket cut 2^7 times: 8 designs (a failing one takes 0.1-3 s)
        m = bisect_down(carries, 0.0, u.payload_mass, digits=2, steps=7, monotone=False)
        out.append(f"a payload of {m:.3g} kg would pass the braking check (found by bisection below the declared "
                   f"{u.payload_mass:.3g} kg, of {moving_mass(robot):.3g} kg moving)")  # fmt: skip
    s_lo, s_hi = u.scale
    for f in (0.5, 0.25, 0.1):
        uu = replace(u, scale=(1 - f * (1 - s_lo), 1 + f * (s_hi - 1)))
        if passes(bounds, uu):
            out.append(f"a scale range of {uu.scale[0]:.3g}–{uu.scale[1]:.3g} would pass the braking check")
            break
    return out or ["no single change tried (velocity × 0.25, payload 0, scale range × 0.1) passes the braking check"]
