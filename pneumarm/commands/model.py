"""``pneumarm model``: the loaded robot parameters and what follows from them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    @app.command("model")
    def model_cmd(
        config: Annotated[
            Path | None, typer.Option(help="Robot config file (TOML); default: the paper's robot")
        ] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object")] = False,
        step_deg: Annotated[
            float, typer.Option(help="Joint grid step for the workspace sample, deg")
        ] = 5.0,
    ) -> None:
        """Print the robot parameters, the torque envelope, the per-muscle force and stroke
        requirements, and the workspace sample at a joint grid step."""
        from controller.model import ConfigError, load_robot
        from pneumarm.commands._model_report import model_report, render_model_report

        try:
            robot = load_robot(config)
        except ConfigError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None
        try:
            report = model_report(robot, step_deg=step_deg)
        except ValueError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None
        if as_json:
            typer.echo(json.dumps(report, indent=2))
        else:
            typer.echo(render_model_report(report))
