"""CLI: ``pneumarm controller``, one robot's controller process (controller.link)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

HELP = "\n\n".join(
    (
        "Run one robot's controller: the real-time loop and its link to the console server.",
        "The controller connects to the server over WebSocket (wss:// with TLS verification in"
        " production), authenticates with the robot's token, and reconnects with backoff"
        " forever. It is the safety authority: it re-plans and re-validates every job locally,"
        " stops by itself when the link is silent for 200 ms (protective stop, docs/safety.md),"
        " and never moves again without an explicit re-arm from the therapist. Telemetry is"
        " spooled to a local SQLite file before it is sent and deleted only once the server"
        " has stored it.",
        "Exactly one plant: --sim (the digital twin) or --hardware nidaq --config RIG_FILE.",
        "Exit codes: 0 stopped (SIGINT / SIGTERM), 2 bad options, 3 the control loop crashed"
        " (valves closed first).",
    )
)


def register(app: typer.Typer) -> None:
    @app.command("controller", help=HELP)
    def controller(
        server: Annotated[
            str,
            typer.Option(
                "--server",
                help="Console server URL: https://host[:port] or wss://host[:port]/path"
                " (http:// / ws:// for a local server). Without a path the robot link"
                " endpoint /api/v1/robots/link is used.",
            ),
        ],
        robot_id: Annotated[
            str,
            typer.Option("--robot-id", help="The robot's serial (or UUID) in the console."),
        ],
        token: Annotated[
            str | None,
            typer.Option(
                "--token",
                envvar="PNEUMARM_ROBOT_TOKEN",
                show_envvar=True,
                help="The robot's token (printed once by pneumarm robots create). Prefer the"
                " environment variable PNEUMARM_ROBOT_TOKEN: command lines are visible to other"
                " users.",
            ),
        ] = None,
        sim: Annotated[
            bool, typer.Option("--sim", help="Drive the digital twin (simulated robot).")
        ] = False,
        patient: Annotated[
            str,
            typer.Option(
                "--patient",
                help="With --sim: the simulated patient preset (none, passive-80kg,"
                " spastic-mild, active-80kg, tremor-80kg, ...; -NNkg sets the mass).",
            ),
        ] = "passive-80kg",
        seed: Annotated[
            int | None,
            typer.Option("--seed", help="With --sim: twin parameter/noise seed (default nominal)."),
        ] = None,
        hardware: Annotated[
            str | None,
            typer.Option("--hardware", help="Real hardware kind: nidaq (NI-DAQmx)."),
        ] = None,
        config: Annotated[
            Path | None,
            typer.Option(
                "--config",
                help="With --hardware nidaq: the rig file (DAQ channels, calibration;"
                " see controller/hardware/rigs/ and docs/hardware.md).",
            ),
        ] = None,
        rate: Annotated[
            float,
            typer.Option("--rate", help="Control loop rate, Hz (200..hardware maximum)."),
        ] = 500.0,
        spool: Annotated[
            Path | None,
            typer.Option(
                "--spool",
                help="Telemetry spool file (SQLite). Default: $PNEUMARM_SPOOL_DIR or"
                " $STATE_DIRECTORY (systemd) or ./var, file telemetry-<robot id>.spool.db.",
            ),
        ] = None,
        ca_file: Annotated[
            Path | None,
            typer.Option(
                "--ca-file",
                help="PEM CA bundle to verify a wss:// server (default: the system trust"
                " store). Verification cannot be turned off.",
            ),
        ] = None,
        robot_file: Annotated[
            Path | None,
            typer.Option(
                "--robot-file", help="Robot description TOML (default: the packaged one)."
            ),
        ] = None,
        config_version: Annotated[
            str | None,
            typer.Option(
                "--config-version",
                help="Robot config version reported to the console (must equal the robot's"
                " record). Default: the robot file's config_version, e.g. pneumarm-2022.",
            ),
        ] = None,
        backoff_max: Annotated[
            float,
            typer.Option("--backoff-max", help="Longest reconnect delay, s (exponential, jitter)."),
        ] = 5.0,
        log_level: Annotated[str, typer.Option("--log-level", help="Log level.")] = "info",
    ) -> None:
        import asyncio
        import logging
        import signal

        from controller.hardware import HardwareUnavailable
        from controller.link.build import ControllerOptions, build_agent
        from controller.link.config import LinkConfig
        from controller.link.control import tighten_switch_interval
        from controller.model.params import ConfigError

        logging.basicConfig(
            level=log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
        )
        if sim == (hardware is not None):
            raise typer.BadParameter("give exactly one of --sim or --hardware nidaq")
        if hardware is not None and hardware != "nidaq":
            raise typer.BadParameter(f"unknown --hardware {hardware!r} (known: nidaq)")
        token = token if token is not None else os.environ.get("PNEUMARM_ROBOT_TOKEN")
        if not token:
            raise typer.BadParameter("no token: pass --token or set PNEUMARM_ROBOT_TOKEN")
        version = config_version or None  # None: the robot file's config_version
        try:
            link = LinkConfig(
                server=server,
                robot_id=robot_id,
                token=token,
                ca_file=str(ca_file) if ca_file else None,
                robot_config_version=version,
                backoff_max=max(backoff_max, 0.1),
            )
            agent = build_agent(
                ControllerOptions(
                    link=link,
                    hardware="nidaq" if hardware else "sim",
                    patient=patient,
                    seed=seed,
                    rig_file=config,
                    rate_hz=rate,
                    spool=spool,
                    robot_file=robot_file,
                )
            )
        except (ValueError, ConfigError, HardwareUnavailable) as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None
        tighten_switch_interval()

        async def main() -> int:
            loop = asyncio.get_running_loop()
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.add_signal_handler(sig, agent.request_stop)
            return await agent.run()

        code = asyncio.run(main())
        raise typer.Exit(code)
