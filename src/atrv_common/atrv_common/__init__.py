"""Plumbing shared by the drivers: serial link base, typed parameter specs, diagnostics helpers."""
