"""Command groups of the pneumarm CLI; each module exposes register(app)."""
