"""Clinical tables (issue 4, part B): patients, exercises, plans, sessions, events, telemetry, assessments.

Placeholder so that part A can import this module; the tables are defined below as they land.
"""
