"""Constrained planning: limits, the CasADi transcription, the problem classes, the solvers
and the check of every returned trajectory (see docs/architecture.md)."""
