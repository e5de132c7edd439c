"""Alembic migrations of the console server's database (see backend.core.migrate)."""
