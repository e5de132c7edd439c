"""Users of a clinic (admins manage them)."""
