"""Named exceptions raised at the boundary, before anything compiles."""


class MjxLandingError(Exception):
    """Base class for errors a user can act on; the message says what to fix."""


class InvalidConfig(MjxLandingError, ValueError):
    """A configuration value (CLI argument, TOML field, dataclass field) is invalid."""


def is_out_of_memory(e: BaseException) -> bool:
    """Whether ``e`` is an accelerator's out-of-memory error (XLA's RESOURCE_EXHAUSTED)."""
    text = str(e)
    return "RESOURCE_EXHAUSTED" in text or "out of memory" in text.lower()
