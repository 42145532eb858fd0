"""The package's small error hierarchy; every class subclasses a built-in so callers can catch either."""


class SqueezeError(Exception):
    """Base of every error this package raises on purpose."""


class ConfigError(SqueezeError, ValueError):
    """A configuration file or override is invalid; the message names the key path and what was expected."""


class FrameError(SqueezeError, ValueError):
    """A wire frame or packet (serial, NatNet, MAVLink) is malformed; the message says which field."""


class CommandError(SqueezeError, RuntimeError):
    """A command to the autopilot was refused or timed out."""


class PreflightError(SqueezeError, RuntimeError):
    """A preflight condition failed; the app does not arm."""


class ArmingError(PreflightError):
    """PX4 refused OFFBOARD or arming on every attempt; the message carries its reasons."""
