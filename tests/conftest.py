"""Shared fixtures. Compiled functions live in session fixtures so each compiles once."""
