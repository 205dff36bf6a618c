"""Named exceptions raised at the boundary, before anything compiles."""


class MjxLandingError(Exception):
    """Base class for errors a user can act on; the message says what to fix."""


class InvalidConfig(MjxLandingError, ValueError):
    """A configuration value (CLI argument, TOML field, dataclass field) is invalid."""
