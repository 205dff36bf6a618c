"""Named exceptions raised at the boundary, before anything compiles."""


class MjxLandingError(Exception):
    """Base class for errors a user can act on; the message says what to fix."""


class InvalidConfig(MjxLandingError, ValueError):
    """A configuration value (CLI argument, TOML field, dataclass field) is invalid."""


def read_toml(path, what: str) -> dict:
    """The TOML table in `path`; `InvalidConfig` naming `what` and the file otherwise.

    `what` starts the message ("Sweep file", "DOE config", ...); a missing file is the
    caller's to report, as each knows where to look for alternatives.
    """
    import tomllib

    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise InvalidConfig(f"{what} {path} is not valid TOML ({e}); fix its syntax.") from None
    except OSError as e:
        raise InvalidConfig(
            f"{what} {path} cannot be read ({e.strerror}); check the path and permissions."
        ) from None
