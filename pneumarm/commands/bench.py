"""``pneumarm bench NAME``: run one benchmark (or ``all``) beside its named peers."""

from __future__ import annotations

import contextlib
import json
import sys
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    @app.command("bench")
    def bench_cmd(
        name: Annotated[str, typer.Argument(help="Benchmark name, or 'all'")],
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object")] = False,
        quick: Annotated[
            bool, typer.Option(help="Small sizes (used by the tests so the code cannot rot)")
        ] = False,
        write_docs: Annotated[
            bool, typer.Option(help="Write the results into docs/benchmarks.md")
        ] = False,
    ) -> None:
        """Run a benchmark. With --json: {"name", "metrics", "peers"}. Names: see
        `pneumarm bench list`."""
        from benchmarks import registry

        if name == "list":
            for n, doc in registry.describe().items():
                typer.echo(f"{n:10s} {doc}")
            return
        names = registry.names() if name == "all" else [name]
        unknown = [n for n in names if n not in registry.names()]
        if unknown:
            typer.echo(
                f"error: unknown benchmark {unknown[0]!r}; known: {', '.join(registry.names())}",
                err=True,
            )
            raise typer.Exit(2)
        results = []
        for n in names:
            # stdout carries only the results: what a benchmark's components print there (viser
            # prints a banner on every server start, whatever ``verbose``) goes to stderr
            with contextlib.redirect_stdout(sys.stderr):
                res = registry.run(n, quick=quick)
            results.append(res)
            if as_json:
                typer.echo(json.dumps(res))
            else:
                typer.echo(registry.render_text(res))
        if write_docs:
            registry.write_docs(results, quick=quick)
