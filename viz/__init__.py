"""Inspection and reporting: rerun logging, plots, report tables."""
