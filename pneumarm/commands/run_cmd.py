"""``pneumarm run``: the whole system on this machine (what ``make run`` starts).

1. the console server with SQLite in ``--data-dir`` (migrations applied, demo clinic seeded:
   ``backend.demo.seed``; the demo logins are generated once and kept in
   ``<data-dir>/demo-login.json``, mode 0600, so every later run can print them);
2. ``--robots N`` demo robots (created or looked up through ``backend.robots.service``; a fresh
   controller token is issued for each at every run, the previous one stops working);
3. one simulated controller per robot as a child OS process:
   ``pneumarm controller --server ws://127.0.0.1:PORT --robot-id ID --token TOKEN --sim
   --patient PRESET`` (when this build has the ``controller`` command; otherwise the server
   runs alone and says so);
4. prints the URL and the demo login, and on Ctrl-C stops the controllers, then the server.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Annotated, Any

import typer

PRESETS = ("passive-80kg", "spastic-mild", "passive-60kg", "spastic-moderate", "active-80kg")
LOGIN_FILE = "demo-login.json"
CLINIC = "Demo Clinic"


def _controller_available() -> bool:
    from pneumarm.cli import app

    names = {c.name or (c.callback.__name__ if c.callback else "") for c in app.registered_commands}
    return "controller" in names


def _demo(settings: Any, robots: int) -> tuple[dict[str, Any], list[dict[str, str]]]:
    """Seed the demo clinic; returns (login, robots [{id, serial, token}])."""
    import uuid

    from backend.core.db import Database
    from backend.core.migrate import upgrade
    from backend.core.security import make_password_hasher

    url = settings.resolved_database_url
    upgrade(url)
    database = Database(url)
    login_path = Path(settings.data_dir) / LOGIN_FILE
    try:
        import backend.demo as demo
        from backend.link.repository import robots_of_clinic_by_serial
        from backend.robots import service as robots_service
        from backend.robots.schemas import RobotCreate

        with database.writer() as s:
            result = demo.seed(s, CLINIC, hasher=make_password_hasher(settings))
            if result["therapist"]["password"]:
                _write_login(login_path, result)
            cid = uuid.UUID(result["clinic_id"])
            admin = _admin_principal(s, cid, result["admin"]["email"])
            first = result["robot"]["serial"]
            by_serial = robots_of_clinic_by_serial(s, cid)
            out: list[dict[str, str]] = []
            for k in range(robots):
                serial = first if k == 0 else f"{first[:-3]}-{k + 1:02d}"
                robot = by_serial.get(serial)
                if robot is None:
                    robot, token = robots_service.create_robot(
                        s,
                        cid,
                        RobotCreate(serial=serial, name=f"Demo Pneumarm {k + 1}"),
                        actor=admin,
                    )
                else:
                    robot, token = robots_service.rotate_token(s, admin, robot.id, None)
                out.append({"id": str(robot.id), "serial": serial, "token": token})
            s.commit()
        login = (
            json.loads(login_path.read_text())
            if login_path.exists()
            else {"therapist": {"email": result["therapist"]["email"], "password": None}}
        )
        return login, out
    finally:
        database.dispose()


def _admin_principal(s: Any, clinic_id: Any, email: str) -> Any:
    from sqlalchemy import select

    from backend.core.security import Principal
    from backend.models import User

    user = s.scalars(select(User).where(User.email == email)).one()
    return Principal(kind="user", id=user.id, clinic_id=clinic_id, label=email, role="admin")


def _write_login(path: Path, result: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"admin": result["admin"], "therapist": result["therapist"]}
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, indent=2)


def _serve_in_thread(settings: Any, host: str, port: int) -> tuple[Any, threading.Thread]:
    import asyncio

    import uvicorn

    from backend.main import create_app
    from pneumarm.commands.server import UVICORN_OPTIONS, limit_malloc_arenas

    limit_malloc_arenas()
    app = create_app(settings)
    config = uvicorn.Config(
        app,
        host=host,
        port=port,
        log_level="warning",
        **UVICORN_OPTIONS,
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=lambda: asyncio.run(server.serve()), daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("the console server did not start")
        time.sleep(0.05)
    return server, thread


def _stop_children(children: list[subprocess.Popen[bytes]]) -> None:
    for p in children:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + 5
    for p in children:
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(2)


def register(app: typer.Typer) -> None:
    @app.command("run")
    def run(
        robots: Annotated[int, typer.Option(min=0, max=50, help="Simulated robots")] = 1,
        host: Annotated[str, typer.Option(help="Bind address")] = "127.0.0.1",
        port: Annotated[int, typer.Option(help="Port (0 = any free port)")] = 8000,
        data_dir: Annotated[
            Path, typer.Option("--data-dir", help="Data directory (SQLite, logs, spools)")
        ] = Path("./var"),
        once: Annotated[
            bool, typer.Option(hidden=True, help="Start, print, stop (used by the tests)")
        ] = False,
    ) -> None:
        """Start the whole system locally: server + SQLite + demo data + N simulated
        controllers (child processes). Ctrl-C stops everything."""
        from pneumarm.commands.server import load_settings

        settings = load_settings(data_dir, None, auto_migrate=False)
        login, demo_robots = _demo(settings, robots)
        server, thread = _serve_in_thread(settings, host, port)
        bound = server.servers[0].sockets[0].getsockname()[1]
        base = f"http://{host}:{bound}"
        children: list[subprocess.Popen[bytes]] = []
        have_controller = _controller_available()
        if have_controller:
            for k, r in enumerate(demo_robots):
                cmd = [
                    sys.executable,
                    "-m",
                    "pneumarm.cli",
                    "controller",
                    "--server",
                    f"ws://{host}:{bound}",
                    "--robot-id",
                    r["id"],
                    "--token",
                    r["token"],
                    "--sim",
                    "--patient",
                    PRESETS[k % len(PRESETS)],
                ]
                children.append(subprocess.Popen(cmd))
        therapist = login.get("therapist", {})
        typer.echo(f"Pneumarm console: {base}/")
        typer.echo(f"  API docs:  {base}/api/docs")
        if therapist.get("password"):
            typer.echo(f"  login:     {therapist['email']} / {therapist['password']}")
        else:
            typer.echo(f"  login:     {therapist.get('email')} (password chosen at the first seed)")
        typer.echo(f"  data:      {Path(settings.data_dir).resolve()}")
        for r in demo_robots:
            typer.echo(f"  robot:     {r['serial']} ({r['id']})")
        if not have_controller:
            typer.echo(
                "  note: this build has no `pneumarm controller` command yet: the server runs"
                " without simulated robots"
            )
        else:
            typer.echo(f"  {len(children)} simulated controller(s) started; Ctrl-C stops all")
        try:
            while not once and thread.is_alive():
                time.sleep(0.5)
                for p in children:
                    if p.poll() is not None and p.returncode not in (0, -2, 130):
                        typer.echo(f"  controller pid {p.pid} exited with {p.returncode}", err=True)
                        children.remove(p)
        except KeyboardInterrupt:
            typer.echo("stopping ...")
        finally:
            _stop_children(children)
            server.should_exit = True
            thread.join(10)
