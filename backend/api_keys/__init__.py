"""API client keys for clinic integrations (created by admins, shown once)."""
