"""Opt-in fast paths compiled with the system C compiler on first use, cached on disk."""
