"""Exceptions of the package. Every message says what is wrong and how to fix it."""


class VergenceError(Exception):
    """Base class of every error raised on purpose by vergence."""


class ConfigError(VergenceError, ValueError):
    """A configuration file or value is invalid (all bad fields are listed at once)."""


class RenderError(VergenceError, RuntimeError):
    """Headless rendering could not be set up (see ``vergence doctor``)."""


class ImageError(VergenceError, ValueError):
    """An image has the wrong shape, dtype or content for the tracker."""


class ModelError(VergenceError, ValueError):
    """A robot / scene model is inconsistent (missing joint, camera, body...)."""


class RunFileError(VergenceError, OSError):
    """A run file is missing, unreadable or does not follow the documented schema."""


class SafetyError(VergenceError, RuntimeError):
    """A command could not be made safe (e.g. NaN state); the run stops cleanly."""
