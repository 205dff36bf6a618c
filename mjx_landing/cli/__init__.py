"""Command line interface: ``mjx-landing <command>``, one module per group of commands,
each with ``add_parser(subparsers)`` and its command function.

Heavy imports (jax, mujoco) happen inside the commands, so argument errors are
reported at once, before anything is imported or compiled.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from mjx_landing.cli import (
    bench,
    calibrate,
    common,
    doe,
    figures,
    impacts,
    info,
    margin,
    replay,
    sweep,
    tracking,
    tune,
    walk,
)

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjx-landing",
        description=(
            "Batched MJX evaluation of humanoid landing on uneven ground: whole-body QP "
            "control, heel-strike walking and hybrid admittance control (Jo, Park, Oh)."
        ),
    )
    from mjx_landing import __version__

    parser.add_argument("--version", action="version", version=f"mjx-landing {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    info.add_parser(sub)
    walk.add_parser(sub)
    sweep.add_parser(sub)  # table2, sweep
    margin.add_parser(sub)
    tracking.add_parser(sub)
    impacts.add_parser(sub)
    calibrate.add_parser(sub)
    figures.add_parser(sub)
    bench.add_parser(sub)
    sweep.add_report_parser(sub)
    replay.add_parser(sub)
    doe.add_parser(sub)
    tune.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_usage(sys.stderr)
        return common.fail("give a command; `mjx-landing --help` lists them.")
    from mjx_landing.errors import MjxLandingError

    if not getattr(args, "dry_run", False):
        common.enable_compile_cache()

    try:
        return int(args.func(args))
    except MjxLandingError as e:
        return common.fail(str(e))
    except OSError as e:  # a full disk, a folder gone read-only: after the run started
        return common.fail(common.os_error_sentence(e))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
