"""Audit log: :func:`record` for every read or change of patient data and every security event;
``GET /api/v1/audit`` for admins."""

from backend.audit.service import record

__all__ = ["record"]
