"""The ``treespec`` command: thin commands over the Python API.

Every spec error prints ``FILE:LINE:COL: dotted.path: message`` lines on
stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import sys
from functools import wraps
from pathlib import Path

import click

from .errors import TreespecError

EXIT_USAGE = 2


def reports_errors(fn):
    """Turn a TreespecError into located lines on stderr and exit status 2."""

    @wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except TreespecError as exc:
            for issue in exc.issues:
                click.echo(f"{issue}", err=True)
            sys.exit(EXIT_USAGE)
        except OSError as exc:  # unwritable output directory, full disk, ...
            click.echo(f"{exc.filename or ''}: {exc.strerror or exc}", err=True)
            sys.exit(1)

    return wrapper


spec_arg = click.argument("spec", type=click.Path(dir_okay=False, path_type=Path))


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="treespec")
def cli() -> None:
    """Compile YAML transform trees into stable velocity policies."""


@cli.command()
@spec_arg
@reports_errors
def validate(spec: Path) -> None:
    """Check SPEC and print a one-screen summary."""
    from .tree import load

    tree = load(spec)
    click.echo(tree.summary())
    click.echo(f"{spec}: valid")


@cli.command()
@spec_arg
@reports_errors
def info(spec: Path) -> None:
    """Summary of SPEC with the compiled graph's sizes."""
    from rich.console import Console
    from rich.table import Table

    from .compile import compile_functions
    from .tree import load

    tree = load(spec)
    click.echo(tree.summary())
    table = Table("function", "instructions", "inputs", "outputs", title="compiled functions")
    for f in compile_functions(tree).all().values():
        shapes = [f"{f.size1_out(i)}x{f.size2_out(i)}" for i in range(f.n_out())]
        table.add_row(f.name(), str(f.n_instructions()),
                      ", ".join(f"{f.name_in(i)}[{f.numel_in(i)}]" for i in range(f.n_in())),
                      ", ".join(shapes))
    Console(width=120).print(table)


@cli.command("compile")
@spec_arg
@click.option("-o", "--output", "out", type=click.Path(file_okay=False, path_type=Path),
              required=True, help="directory to write the saved policy to")
@click.option("--target", type=click.Choice(["casadi", "c"]), default="casadi", show_default=True,
              help="casadi: serialized CasADi functions; c: C99 source, header and build files")
@reports_errors
def compile_cmd(spec: Path, out: Path, target: str) -> None:
    """Compile SPEC and write the policy to OUT (with manifest.json)."""
    from .tree import load

    policy = load(spec).compile(native=False)
    if target == "casadi":
        policy.save(out)
        click.echo(f"wrote {out}/ ({len(policy.functions)} CasADi functions, manifest.json)")
        return
    result = policy.export_c(out)
    click.echo(f"wrote {out}/: " + ", ".join(p.name for p in result.files))
    for message in result.messages:
        click.echo(message)


@cli.command()
def schema() -> None:
    """Print the JSON schema of the spec format."""
    from .spec import schema_json

    click.echo(schema_json(), nl=False)


@cli.command()
@spec_arg
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, path_type=Path),
              default=Path("tree.png"), show_default=True)
@reports_errors
def graph(spec: Path, out: Path) -> None:
    """Draw SPEC's transform tree (root, task nodes, leaves) to a PNG."""
    from .plots import draw_tree
    from .tree import load

    draw_tree(load(spec), out)
    click.echo(f"wrote {out}")


@cli.command()
@spec_arg
@click.option("-o", "--output", "out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("out/demo"), show_default=True)
@click.option("--duration", default=6.0, show_default=True, help="rollout length (s)")
@click.option("--dt", default=0.01, show_default=True, help="RK4 step (s)")
@reports_errors
def demo(spec: Path, out: Path, duration: float, dt: float) -> None:
    """Compile SPEC, save it, and roll it out from the posture's rest (or q = 0)."""
    from .demo import run_demo

    for line in run_demo(spec, out, duration, dt):
        click.echo(line)


def main() -> None:
    cli(prog_name="treespec")


if __name__ == "__main__":
    main()
