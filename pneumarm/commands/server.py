"""CLI commands of the console server: ``serve``, ``db upgrade|backup``, ``users create``,
``api-keys create``, ``robots create``, ``demo-seed``.

Every command finds the database from ``--data-dir`` / ``--database-url`` or from
``PNEUMARM_DATA_DIR`` / ``PNEUMARM_DATABASE_URL`` (the options win)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

if TYPE_CHECKING:
    from backend.core.settings import Settings

DataDir = Annotated[
    Path | None,
    typer.Option("--data-dir", help="Data directory (default ./var or PNEUMARM_DATA_DIR)"),
]
DatabaseUrl = Annotated[
    str | None,
    typer.Option("--database-url", help="SQLAlchemy URL (default: SQLite in the data dir)"),
]


def load_settings(data_dir: Path | None, database_url: str | None, **extra: Any) -> Settings:
    """Settings from the environment, overridden by the command-line options."""
    from backend.core.settings import Settings, UnsafeSettingsError

    overrides: dict[str, Any] = dict(extra)
    if data_dir is not None:
        overrides["data_dir"] = data_dir
    if database_url is not None:
        overrides["database_url"] = database_url
    try:
        return Settings(**overrides)
    except UnsafeSettingsError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    except ValueError as exc:  # pydantic ValidationError is a ValueError
        errors = getattr(exc, "errors", None)
        lines = (
            [f"{'.'.join(map(str, e['loc'])) or 'settings'}: {e['msg']}" for e in errors()]
            if callable(errors)
            else [str(exc)]
        )
        typer.echo("error: " + "\n  ".join(lines), err=True)
        raise typer.Exit(2) from None


def _session(settings: Settings) -> Any:
    from backend.core.db import Database
    from backend.core.migrate import upgrade

    upgrade(settings.resolved_database_url)
    return Database(settings.resolved_database_url)


def _fail(message: str, code: int = 1) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


#: uvicorn settings of every console server this CLI starts (``serve``, ``run``)
UVICORN_OPTIONS: dict[str, Any] = {
    "access_log": False,  # ours logs route templates, never raw paths or queries
    "proxy_headers": True,
    "server_header": False,
    # No permessage-deflate on WebSockets: the robots' msgpack float arrays barely compress, a
    # viewer's chart stream is ~15 kB/s, and deflating every frame took 7 % of the event
    # loop's time at 20 robots and 20 viewers (py-spy, benchmarks.soak)
    "ws_per_message_deflate": False,
}


#: glibc malloc arenas for this process (``M_ARENA_MAX``); see :func:`limit_malloc_arenas`
MALLOC_ARENAS = 2


def limit_malloc_arenas(arenas: int = MALLOC_ARENAS) -> bool:
    """Cap glibc's malloc arenas (as ``MALLOC_ARENA_MAX`` would) before the server starts its
    threads. glibc gives threads that allocate concurrently arenas of their own, up to 8 per
    core, and memory freed in one arena is not reused by the others: the server's worker,
    committer and checkpoint threads made its RSS creep. 3-minute soak (20 robots, 50 users,
    20 viewers; ``benchmarks.soak``): RSS at 180 s 467 -> 436 MB, growth after the telemetry
    caches filled (120-180 s) 17 -> 11 MB; API p99 62 vs 66 ms (noise). The arenas are
    shared under a lock, which costs a GIL-bound process nothing measurable. False where there
    is no glibc (the call is skipped)."""
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    if not name:
        return False
    try:
        libc = ctypes.CDLL(name)
        return bool(libc.mallopt(-8, arenas))  # M_ARENA_MAX = -8 (malloc.h)
    except (OSError, AttributeError):
        return False


def _freeze_heap_after_startup(application: Any) -> None:
    """Once the server has started (migrations, routers' warm-ups), move every object alive into
    the collector's permanent generation (``gc.freeze``): the app's heap is long-lived, and the
    full collections that kept re-scanning it paused the event loop for 100-230 ms about once
    a second under load (issue 4: the latency tail). New objects are collected as before. Only
    for this one-app process, not for ``create_app`` (tests build many apps)."""
    import gc
    from contextlib import asynccontextmanager

    startup = application.router.lifespan_context

    @asynccontextmanager
    async def lifespan(app: Any) -> Any:
        async with startup(app) as state:
            gc.collect()
            gc.freeze()
            yield state

    application.router.lifespan_context = lifespan


def register(app: typer.Typer) -> None:
    db_app = typer.Typer(help="Database: migrations and backups.", no_args_is_help=True)
    users_app = typer.Typer(help="Console users.", no_args_is_help=True)
    keys_app = typer.Typer(help="API client keys for clinic integrations.", no_args_is_help=True)
    robots_app = typer.Typer(help="Robots and their controller tokens.", no_args_is_help=True)
    app.add_typer(db_app, name="db")
    app.add_typer(users_app, name="users")
    app.add_typer(keys_app, name="api-keys")
    app.add_typer(robots_app, name="robots")

    @app.command("serve")
    def serve(
        host: Annotated[str, typer.Option(help="Bind address")] = "127.0.0.1",
        port: Annotated[int, typer.Option(help="Port (0 = any free port)")] = 8000,
        data_dir: DataDir = None,
        database_url: DatabaseUrl = None,
        log_level: Annotated[str, typer.Option(help="Log level")] = "info",
    ) -> None:
        """Run the console server (uvicorn, one worker; migrations are applied at start)."""
        import uvicorn

        from backend.main import create_app

        limit_malloc_arenas()
        settings = load_settings(data_dir, database_url, log_level=log_level.upper())
        application = create_app(settings)
        _freeze_heap_after_startup(application)
        uvicorn.run(
            application,
            host=host,
            port=port,
            log_level=log_level.lower(),
            **UVICORN_OPTIONS,
        )

    @db_app.command("upgrade")
    def db_upgrade(data_dir: DataDir = None, database_url: DatabaseUrl = None) -> None:
        """Apply all migrations."""
        from backend.core.migrate import current_heads, upgrade

        settings = load_settings(data_dir, database_url)
        url = settings.resolved_database_url
        upgrade(url)
        typer.echo(f"database at revision {', '.join(sorted(current_heads(url)))}")

    @db_app.command("backup")
    def db_backup(
        path: Annotated[Path, typer.Argument(help="Backup file to write (must not exist)")],
        data_dir: DataDir = None,
        database_url: DatabaseUrl = None,
    ) -> None:
        """Consistent online backup of the SQLite database (safe while the server runs); for
        PostgreSQL, prints the pg_dump command to use."""
        from backend.core.backup import BackupError, backup_sqlite, pg_dump_command

        settings = load_settings(data_dir, database_url)
        url = settings.resolved_database_url
        if url.startswith("postgresql"):
            typer.echo(pg_dump_command(url, path))
            return
        try:
            info = backup_sqlite(url, path)
        except BackupError as exc:
            _fail(str(exc))
        typer.echo(
            f"backup written to {path} ({info['bytes']} bytes, integrity {info['integrity']})"
        )

    @users_app.command("create")
    def users_create(
        clinic: Annotated[str, typer.Option(help="Clinic name (created if missing)")],
        email: Annotated[str, typer.Option(help="Login email")],
        role: Annotated[str, typer.Option(help="admin | therapist")],
        password_stdin: Annotated[
            bool, typer.Option("--password-stdin", help="Read the password from standard input")
        ] = False,
        full_name: Annotated[str, typer.Option(help="Display name")] = "",
        data_dir: DataDir = None,
        database_url: DatabaseUrl = None,
    ) -> None:
        """Create a user (the password is read from stdin, never from the command line)."""
        from pydantic import ValidationError

        from backend.core.errors import ProblemError
        from backend.core.security import make_password_hasher
        from backend.users.schemas import UserCreate
        from backend.users.service import create_user, get_or_create_clinic

        if not password_stdin:
            _fail("pass --password-stdin and the password on standard input", 2)
        password = sys.stdin.readline().rstrip("\r\n")
        settings = load_settings(data_dir, database_url)
        database = _session(settings)
        try:
            data = UserCreate(
                email=email,
                full_name=full_name or email.split("@")[0],
                role=role,
                password=password,
            )  # type: ignore[arg-type]
            with database.writer() as s:
                c = get_or_create_clinic(s, clinic)
                user = create_user(s, make_password_hasher(settings), c.id, data)
                s.commit()
                typer.echo(f"created {user.role} {user.email} in clinic {clinic!r} (id {user.id})")
        except ValidationError as exc:
            _fail("; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()))
        except ProblemError as exc:
            _fail(exc.detail or exc.title)
        finally:
            database.dispose()

    @keys_app.command("create")
    def api_keys_create(
        clinic: Annotated[str, typer.Option(help="Clinic name (must exist)")],
        name: Annotated[str, typer.Option(help="What the key is for")],
        scope: Annotated[
            list[str] | None, typer.Option("--scope", help="Scope (repeat); default: all read")
        ] = None,
        data_dir: DataDir = None,
        database_url: DatabaseUrl = None,
    ) -> None:
        """Create an API key; the key is printed once (only its hash is stored)."""
        from backend.api_keys.service import create_api_key
        from backend.core.security import SCOPES
        from backend.users.repository import clinic_by_name

        scopes = scope or [s for s in SCOPES if s.startswith("read:")]
        unknown = [s for s in scopes if s not in SCOPES]
        if unknown:
            _fail(f"unknown scope(s) {unknown}; known: {', '.join(SCOPES)}", 2)
        settings = load_settings(data_dir, database_url)
        database = _session(settings)
        try:
            with database.writer() as s:
                c = clinic_by_name(s, clinic)
                if c is None:
                    _fail(f"no clinic named {clinic!r}")
                    return
                row, key = create_api_key(s, c.id, name, scopes)
                s.commit()
            typer.echo(key)
            typer.echo(
                f"(key id {row.key_id}, scopes {' '.join(row.scopes)}; shown once)", err=True
            )
        finally:
            database.dispose()

    @robots_app.command("create")
    def robots_create(
        clinic: Annotated[str, typer.Option(help="Clinic name (must exist)")],
        serial: Annotated[str, typer.Option(help="Robot serial number")],
        name: Annotated[str, typer.Option(help="Display name")] = "",
        data_dir: DataDir = None,
        database_url: DatabaseUrl = None,
    ) -> None:
        """Register a robot; prints its id and controller token (shown once)."""
        from pydantic import ValidationError

        from backend.core.errors import ProblemError
        from backend.robots.schemas import RobotCreate
        from backend.robots.service import create_robot
        from backend.users.repository import clinic_by_name

        settings = load_settings(data_dir, database_url)
        database = _session(settings)
        try:
            data = RobotCreate(serial=serial, name=name)
            with database.writer() as s:
                c = clinic_by_name(s, clinic)
                if c is None:
                    _fail(f"no clinic named {clinic!r}")
                    return
                robot, token = create_robot(s, c.id, data)
                s.commit()
            typer.echo(f"id {robot.id}")
            typer.echo(f"token {token}")
        except ValidationError as exc:
            _fail("; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()))
        except ProblemError as exc:
            _fail(exc.detail or exc.title)
        finally:
            database.dispose()

    @app.command("demo-seed")
    def demo_seed(
        clinic: Annotated[str, typer.Option(help="Clinic name")] = "Demo Clinic",
        data_dir: DataDir = None,
        database_url: DatabaseUrl = None,
    ) -> None:
        """Fill a clinic with demo data (an admin, a therapist, patients with past sessions and
        assessments) and print the logins."""
        settings = load_settings(data_dir, database_url)
        database = _session(settings)
        try:
            try:
                import backend.demo as demo  # part B's module
            except ModuleNotFoundError as exc:
                if exc.name != "backend.demo":
                    raise
                _fail("demo data is not available in this build (backend.demo is missing)")
                return
            with database.writer() as s:
                result = demo.seed(s, clinic)
                s.commit()
            if result:
                typer.echo(result if isinstance(result, str) else str(result))
        finally:
            database.dispose()
