"""Error family of pinbarrier.

Every error raised on purpose by the library derives from :class:`PinbarrierError`, so a
caller can catch one type. Each message names what was wrong (joint, time, value, bound) and
what to do about it, so that it can be shown to the user as it is.
"""

from __future__ import annotations


class PinbarrierError(Exception):
    """Base class of every error raised by pinbarrier."""


class URDFError(PinbarrierError):
    """The URDF file is missing, unreadable or not a serial arm we can control."""


class JointError(PinbarrierError):
    """A joint name is unknown, or a joint is of a type the tracker cannot handle."""


class BoundsError(PinbarrierError):
    """Joint bounds are malformed (lower >= upper, non-finite where a finite value is needed)."""


class StateOutsideBoundsError(BoundsError):
    """A start state or a sample of the desired trajectory lies outside the bounds."""


class ShapeError(PinbarrierError):
    """An array has the wrong shape."""


class NonFiniteError(PinbarrierError):
    """A NaN or an infinity appeared in an input or in a computed torque."""


class ConfigError(PinbarrierError):
    """A controller name, a gain or a configuration file entry is invalid."""


class InertiaError(URDFError):
    """A link's mass or inertia is not one a rigid body can have, or a joint moves no mass at all."""


class ResultFileError(PinbarrierError, ValueError):
    """A saved run (``.npz``) is missing, truncated, or not a file written by :meth:`TrackingResult.save`."""


class OutputPathError(PinbarrierError):
    """An output path cannot be written (its folder is a file, it is a folder, or it is not writable)."""


class PinbarrierWarning(UserWarning):
    """Something was accepted but interpreted: e.g. a URDF limit of 0 read as "no limit"."""


class VizError(PinbarrierError):
    """The scene cannot be built (geometry missing, viewer server failed to start, no browser for a screenshot)."""


class UncertaintyError(ConfigError):
    """A declared uncertainty (parameter scale, payload, push, sensor error) is malformed."""


class NotCertifiedError(PinbarrierError):
    """The safety certificate refused a run: the bounds cannot be guaranteed for the declared set."""


class IsolationError(PinbarrierError):
    """A ROS 2 run could not be put in its own network namespace (only loopback), so it was not started."""
