"""Robots of a clinic and their controller tokens."""
