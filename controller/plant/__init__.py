"""Pneumarm."""
