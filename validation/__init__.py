"""Validation of hradio against Mitsuba path-traced references (see validation.cases)."""
