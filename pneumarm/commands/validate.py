"""``pneumarm validate``: the paper's experiments on the digital twin, beside the paper."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def _parse_option(text: str) -> tuple[str, object]:
    from controller.validation.run import parse_option

    try:
        return parse_option(text)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None


def _floats(text: str | None, scale: float) -> tuple[float, ...] | None:
    """'20,30,40' -> (20 scale, 30 scale, 40 scale); None stays None."""
    if text is None:
        return None
    try:
        return tuple(float(x) * scale for x in text.split(",") if x.strip())
    except ValueError:
        raise ValueError(f"expected comma-separated numbers, got {text!r}") from None


def register(app: typer.Typer) -> None:
    @app.command("validate")
    def validate_cmd(
        controller: Annotated[
            str | None,
            typer.Option(
                help="Controller name (paper-fuzzy, fuzzy-pd, pid, gpc); default: the best"
            ),
        ] = None,
        patient: Annotated[
            str,
            typer.Option(
                help="Twin patient preset: passive[-NNkg], mild, moderate, severe (spastic-*), none"
            ),
        ] = "passive",
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object")] = False,
        plots: Annotated[
            Path | None, typer.Option(help="Write PNG plots like the paper's Figures 10-12 here")
        ] = None,
        seed: Annotated[
            int, typer.Option(help="Twin parameter draw (TwinParams.sample(seed)); 0 = nominal")
        ] = 1,
        quick: Annotated[
            bool, typer.Option(help="A reduced set of short experiments (tests)")
        ] = False,
        calibration: Annotated[
            bool,
            typer.Option(
                help="Calibrate the potentiometers first (lab procedure against an external "
                "reference) and feed the controller calibrated readings"
            ),
        ] = True,
        pressure_sensors: Annotated[
            bool, typer.Option(help="Fit the twin's couple pressure sensors (inner loops use them)")
        ] = False,
        body_mass: Annotated[float, typer.Option(help="Patient body mass, kg")] = 80.0,
        set_: Annotated[
            list[str] | None,
            typer.Option("--set", help="Controller option KEY=VALUE (JSON value), repeatable"),
        ] = None,
        sweep: Annotated[
            bool,
            typer.Option(
                "--sweep",
                help="Instead of the paper's experiments: the speed sweep (the 300 mm circle at "
                "several peak hand speeds, the 40 deg joint tracking at several periods), max "
                "error per speed and the highest speed meeting each goal; with --quick a short "
                "sweep (tests)",
            ),
        ] = False,
        sweep_speeds: Annotated[
            str | None,
            typer.Option(help="--sweep: circle peak hand speeds, mm/s, comma-separated"),
        ] = None,
        sweep_periods: Annotated[
            str | None,
            typer.Option(help="--sweep: joint tracking periods, s, comma-separated"),
        ] = None,
        calibration_intervals: Annotated[
            int | None,
            typer.Option(help="Grid intervals of the calibration procedure (default 36)"),
        ] = None,
        valve_id: Annotated[
            bool,
            typer.Option(
                "--valve-id",
                help="Measure the unit's 8 valve conductances first (bench procedure with "
                "temporary pressure gauges) and give them to the controller",
            ),
        ] = False,
    ) -> None:
        """Run steps per joint (15/30/45 deg), position accuracy, joint trajectories, the
        horizontal and vertical lines and the 300 mm circle on the twin; print each result on the
        true angle and in the sensor frame beside the paper's figure. --json: {"controller",
        "patient", "results": {...}}. --sweep: {"controller", "patient", "sweep": {"circle",
        "track_shoulder", "track_elbow"}}."""
        from controller.control import BEST_CONTROLLER, CONTROLLERS
        from controller.validation.report import render_text
        from controller.validation.run import ValidationConfig, run_validation

        name = controller or BEST_CONTROLLER
        if name not in CONTROLLERS:
            typer.echo(
                f"error: unknown controller {name!r}; known: {', '.join(CONTROLLERS)}", err=True
            )
            raise typer.Exit(2)
        options = dict(_parse_option(s) for s in (set_ or []))
        from controller.validation.run import PATIENT_ALIASES

        preset = PATIENT_ALIASES.get(patient, patient)
        cfg = ValidationConfig(
            controller=name,
            patient=preset,
            body_mass=body_mass,
            seed=None if seed == 0 else seed,
            quick=quick,
            calibration=calibration,
            pressure_sensors=pressure_sensors,
            options=options,
            calibration_intervals=calibration_intervals,
            valve_identification=valve_id,
        )
        progress = None if as_json else (lambda msg: typer.echo(f"  {msg}", err=True))
        if sweep:
            from controller.validation.sweep import render_sweep, run_sweep

            try:
                speeds = _floats(sweep_speeds, 1e-3)
                periods = _floats(sweep_periods, 1.0)
                report = run_sweep(cfg, speeds, periods, progress=progress)
            except ValueError as exc:
                typer.echo(f"error: {exc}", err=True)
                raise typer.Exit(2) from None
            typer.echo(json.dumps(report, indent=2) if as_json else render_sweep(report))
            return
        try:
            run = run_validation(cfg, progress=progress)
        except ValueError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None
        if plots is not None:
            from controller.model import default_robot
            from controller.validation.plots import write_plots

            title = f"{name}, patient {preset}, seed {seed}"
            written = write_plots(plots, run.experiments, run.records, default_robot(), title)
            run.report["plots"] = [str(p) for p in written]
        if as_json:
            typer.echo(json.dumps(run.report, indent=2))
        else:
            typer.echo(render_text(run.report))
            for p in run.report.get("plots", []):
                typer.echo(f"plot: {p}")
