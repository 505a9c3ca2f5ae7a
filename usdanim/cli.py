"""The ``usdanim`` command line. The only place that turns library exceptions into messages and exit codes."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from . import __version__
from .errors import UsdanimError
from .progress import info


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="usdanim")
def cli() -> None:
    """Scanned rooms to animation-ready OpenUSD stages, and sketched avatar motion over them."""


@cli.command()
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--seed", type=int, default=0, show_default=True, help="Layout, colours and noise of the room.")
@click.option("--frames", type=click.IntRange(min=1), default=300, show_default=True, help="Frames to render.")
def synth(out: Path, seed: int, frames: int) -> None:
    """Render a procedural furnished room into a ScanNet-layout scan folder OUT, with ground truth."""
    from .synth.generate import SynthOptions, synthesize

    start = time.perf_counter()
    summary = synthesize(out, SynthOptions(seed=seed, frames=frames))
    labels = ", ".join(o["label"] for o in summary["objects"])
    info(f"synth: {frames} frames of room seed {seed} in {time.perf_counter() - start:.1f} s -> {out}")
    info(f"synth: objects: {labels}; invalid poses: {len(summary['invalid_frames'])} frames")


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI; user errors become one line on stderr and exit status 1."""
    try:
        cli.main(args=argv, prog_name="usdanim", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except click.exceptions.Abort:
        click.echo("usdanim: aborted", err=True)
        return 1
    except UsdanimError as exc:
        click.echo(f"usdanim: error: {exc}", err=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
