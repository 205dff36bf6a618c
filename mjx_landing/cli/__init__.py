"""Command line interface: ``mjx-landing <command>``."""

from mjx_landing.cli.app import build_parser, main

__all__ = ["build_parser", "main"]
