"""``pneumarm``: one command for operators, engineers and the Makefile.

Every command group lives in its own module under ``pneumarm.commands`` and registers itself
here; heavy imports happen inside the commands so ``pneumarm --help`` stays fast.
"""

from __future__ import annotations

import typer

from pneumarm.commands import bench, controller_cmd, model, run_cmd, server, validate

app = typer.Typer(
    name="pneumarm",
    help=(
        "Pneumarm: software for the 2-DOF pneumatic-muscle upper-limb rehabilitation robot.\n\n"
        "Robot model and simulation: `model`, `validate`, `bench`.\n"
        "Console server: `serve`, `db`, `users`, `api-keys`, `robots`, `demo-seed`.\n"
        "Robots: `controller` (one process per robot), `run` (the whole system locally)."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

for _module in (model, validate, bench, server, controller_cmd, run_cmd):
    _module.register(app)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
