"""Authentication: browser login sessions, API keys and robot tokens."""
