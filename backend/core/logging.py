"""Logging: one format, the request id on every line, and a filter that keeps secrets and
patient data out of the logs.

Policy (what makes "no patient data in logs" hold): the server never logs request or response
bodies, query strings or raw paths (the access log uses the *route template*, e.g.
``/api/v1/patients/{patient_id}``), SQL parameters are hidden (``hide_parameters``) and
SQLAlchemy's statement echo is off. :class:`RedactingFilter` additionally scrubs anything that
looks like a credential (API keys, robot tokens, bearer headers, cookies, passwords).
"""

from __future__ import annotations

import contextvars
import json
import logging
import re
import sys

request_id_var: contextvars.ContextVar[str] = contextvars.ContextVar("request_id", default="-")

_PATTERNS = [
    (re.compile(r"pk_[A-Za-z0-9]+_[A-Za-z0-9_\-]+"), "pk_[REDACTED]"),
    (re.compile(r"rt_[0-9a-f]{32}_[A-Za-z0-9_\-]+"), "rt_[REDACTED]"),
    (re.compile(r"(?i)(bearer\s+)[^\s'\"]+"), r"\1[REDACTED]"),
    (re.compile(r"(?i)((?:pneumarm_session|pneumarm_csrf|x-csrf-token)[=:]\s*)[^\s;,'\"]+"),
     r"\1[REDACTED]"),
    (re.compile(r"(?i)(\"?password\"?\s*[=:]\s*)(\"[^\"]*\"|'[^']*'|[^\s,}]+)"), r"\1[REDACTED]"),
    (re.compile(r"\$argon2id\$[^\s'\"]+"), "$argon2id$[REDACTED]"),
]


def redact(text: str) -> str:
    for pattern, repl in _PATTERNS:
        text = pattern.sub(repl, text)
    return text


class RedactingFilter(logging.Filter):
    """Adds ``request_id`` to records and scrubs credentials from the message and traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        record.request_id = request_id_var.get()
        try:
            message = record.getMessage()
        except Exception:  # a bad format string: keep the raw msg
            message = str(record.msg)
        clean = redact(message)
        if clean != message or record.args:
            record.msg, record.args = clean, None
        if record.exc_info and not record.exc_text:
            record.exc_text = redact(logging.Formatter().formatException(record.exc_info))
        elif record.exc_text:
            record.exc_text = redact(record.exc_text)
        return True


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        out = {
            "t": self.formatTime(record),
            "level": record.levelname,
            "logger": record.name,
            "request_id": getattr(record, "request_id", "-"),
            "msg": record.getMessage(),
        }
        if record.exc_text:
            out["exc"] = record.exc_text
        return json.dumps(out)


_installed = False


def setup_logging(level: str = "INFO", *, as_json: bool = False) -> None:
    """Configure the root logger once (idempotent): one stderr handler with the filter."""
    global _installed
    root = logging.getLogger()
    if not _installed:
        handler = logging.StreamHandler(sys.stderr)
        handler.addFilter(RedactingFilter())
        handler.setFormatter(
            JsonFormatter()
            if as_json
            else logging.Formatter(
                "%(asctime)s %(levelname)s %(name)s [%(request_id)s] %(message)s"
            )
        )
        root.addHandler(handler)
        _installed = True
    root.setLevel(level.upper())
    install_filter()


def install_filter() -> None:
    """Attach the filter to our loggers (so records are scrubbed before any handler, including
    pytest's capture, sees them) and keep SQL statement logs off."""
    for name in ("pneumarm", "backend", "uvicorn", "uvicorn.error", "fastapi"):
        lg = logging.getLogger(name)
        if not any(isinstance(f, RedactingFilter) for f in lg.filters):
            lg.addFilter(RedactingFilter())
    logging.getLogger("sqlalchemy.engine").setLevel(logging.WARNING)
    logging.getLogger("httpx").setLevel(logging.WARNING)  # client URLs may carry queries
