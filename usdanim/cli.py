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
@click.option("--room", type=click.Choice(["living", "bedroom"]), default="living", show_default=True,
              help="Room type: a living room (sofa or bed, table and chairs, shelf or cabinet, a box), or a bedroom "
                   "(bed between two nightstands, a wardrobe, pictures on the walls).")  # fmt: skip
def synth(out: Path, seed: int, frames: int, room: str) -> None:
    """Render a procedural furnished room into a ScanNet-layout scan folder OUT, with ground truth."""
    from .synth.generate import SynthOptions, synthesize

    start = time.perf_counter()
    summary = synthesize(out, SynthOptions(seed=seed, frames=frames, room=room))
    labels = ", ".join(o["label"] for o in summary["objects"])
    info(f"synth: {frames} frames of room seed {seed} ({room}) in {time.perf_counter() - start:.1f} s -> {out}")
    info(f"synth: objects: {labels}; invalid poses: {len(summary['invalid_frames'])} frames")


_BUILD_OPTIONS = [
    click.option("--voxel-size", type=float, default=0.02, show_default=True, help="TSDF voxel size in metres."),
    click.option("--frame-step", type=int, default=1, show_default=True, help="Use every K-th frame."),
    click.option("--depth-scale", type=float, default=1000.0, show_default=True, help="Depth units per metre."),
    click.option("--depth-max", type=float, default=5.0, show_default=True, help="Ignore depth beyond this (m)."),
    click.option("--device", default="CPU:0", show_default=True, help="Open3D device for fusion, e.g. CUDA:0."),
    click.option("--skip-corrupt", is_flag=True, help="Skip frames whose images are corrupt instead of failing."),
    click.option("--proxy-voxel-size", type=float, default=0.05, show_default=True, help="Proxy voxel size (m)."),
    click.option(
        "--proxy-faces",
        type=click.IntRange(min=12),
        default=500,
        show_default=True,
        help="Face budget of each object proxy.",
    ),  # fmt: skip
    click.option(
        "--dynamic-objects",
        is_flag=True,
        help="Also cut every object's proxy into convex pieces (CoACD): a rigid body for physics engines.",
    ),
]


def build_options(f):
    """The options of ``usdanim build`` (shared by ``build-all``)."""
    for option in reversed(_BUILD_OPTIONS):
        f = option(f)
    return f


def _options(kw: dict):
    from .commands.build import BuildOptions

    names = ("voxel_size", "frame_step", "depth_scale", "depth_max", "device", "skip_corrupt", "proxy_voxel_size",
             "proxy_faces", "dynamic_objects")  # fmt: skip
    return BuildOptions(*(kw[n] for n in names))


@cli.command()
@click.argument("scan", type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Output folder: OUT/scene.usda and OUT/layers/*.",
)
@build_options
def build(scan: Path, out: Path, **kw) -> None:
    """Fuse the scan folder SCAN into OUT/scene.usda: mesh, gravity, floor, planes, objects and proxies."""
    from .commands.build import build as run_build

    start = time.perf_counter()
    run_build(scan, out, _options(kw))
    info(f"build: done in {time.perf_counter() - start:.1f} s")


@cli.command(name="build-all")
@click.argument("scans", type=click.Path(path_type=Path))
@click.option("-o", "--out", "outs", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Output root: OUTS/<scan name>/scene.usda, OUTS/summary.json and summary.csv.")  # fmt: skip
@click.option("--scheduler", default=None, help="A running Dask scheduler (tcp://host:8786); default: a local cluster.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Worker processes of the local cluster (default: half the cores).")  # fmt: skip
@build_options
def build_all_command(scans: Path, outs: Path, scheduler: str | None, workers: int | None, **kw) -> None:
    """Build every scan folder under SCANS into OUTS/<name>/ on Dask: skips what is up to date, records what
    fails and goes on, ends with a summary table. Exit 1 when a scan failed."""
    from .dataset.runner import all_ok, build_all

    start = time.perf_counter()
    rows = build_all(scans, outs, _options(kw), scheduler, workers)
    failed = [r["scan"] for r in rows if not all_ok([r])]
    info(f"build-all: {len(rows) - len(failed)} of {len(rows)} scans built or up to date in "
         f"{time.perf_counter() - start:.0f} s" + (f"; failed: {', '.join(failed)}" if failed else ""))  # fmt: skip
    if failed:
        raise SystemExit(1)


@cli.command(name="eval")
@click.argument("out", type=click.Path(path_type=Path))
@click.argument("scan", type=click.Path(path_type=Path))
def eval_command(out: Path, scan: Path) -> None:
    """Metrics of the stage in OUT against SCAN/ground_truth (scans made by synth), as JSON on stdout."""
    import json

    from .commands.evaluation import evaluate

    click.echo(json.dumps(evaluate(out, scan), indent=2, sort_keys=True))


@cli.command(name="sketch")
@click.argument("stage", type=click.Path(path_type=Path))
@click.argument("strokes", type=click.Path(path_type=Path))
@click.option("--name", default="shot", show_default=True, help="Shot name: OUT/shots/NAME.usda.")
@click.option("--recognizer", type=click.Choice(["dollar", "protractor"]), default="dollar", show_default=True)
@click.option("--clips", type=click.Choice(["captured", "procedural"]), default="captured", show_default=True,
              help="Captured motion clips (usdanim clips list), or the built-in procedural ones.")  # fmt: skip
@click.option("--character", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A UsdSkel character (.usd/.usda/.usdc/.usdz) to play the shot instead of the built-in body; "
                   "it is referenced, not copied.")  # fmt: skip
def sketch_command(stage: Path, strokes: Path, name: str, recognizer: str, clips: str, character: Path | None) -> None:
    """Turn the strokes in STROKES into an avatar animation over STAGE (a build's scene.usda)."""
    from .commands.shot import sketch

    start = time.perf_counter()
    path = sketch(stage, strokes, name, recognizer, clips=clips, character=character)
    info(f"sketch: {path} in {time.perf_counter() - start:.1f} s")


@cli.command(name="draw")
@click.argument("stage", type=click.Path(path_type=Path))
@click.option(
    "--shot",
    default="shot",
    show_default=True,
    help="Shot name: saves OUT/shots/NAME.strokes.json and its layers; reopens it if saved before.",
)
@click.option("--port", type=click.IntRange(0, 65535), default=8780, show_default=True, help="0: any free port.")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to listen on.")
@click.option("--no-browser", is_flag=True, help="Print the URL only; do not open a browser.")
@click.option("--scan", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="The scan folder whose photos to draw on (default: the one the build recorded).")  # fmt: skip
def draw_command(stage: Path, shot: str, port: int, host: str, no_browser: bool, scan: Path | None) -> None:
    """A local web page to draw strokes over STAGE (a build's scene.usda) on the scan's photos or a 3D view,
    watch the avatar do them, and save the shot."""
    from .draw.launch import serve

    serve(stage, shot, host, port, not no_browser, scan)


_template_dir_option = click.option(
    "--dir",
    "folder",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="User template folder (default: $USDANIM_TEMPLATES or ~/.local/share/usdanim/templates).",
)


def _add_clips() -> None:
    from .clips_cli import clips

    cli.add_command(clips)


_add_clips()


@cli.group()
def templates() -> None:
    """Motion templates of the recognizer ($1 gesture-log XML): list, add, test."""


@templates.command(name="list")
@_template_dir_option
def templates_list(folder: Path | None) -> None:
    """Templates per motion, built-in and the user's."""
    from .sketch.gesture_xml import read_folder
    from .sketch.templates import builtin_dir, user_dir

    folder = folder or user_dir()
    for source, path in (("built-in", builtin_dir()), ("user", folder)):
        gestures = read_folder(path) if path.is_dir() else []
        counts: dict[str, int] = {}
        for g in gestures:
            counts[g.label] = counts.get(g.label, 0) + 1
        summary = ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "none"
        click.echo(f"{source} ({path}): {summary}")


@templates.command(name="add")
@click.argument("name")
@click.argument("strokes", type=click.Path(path_type=Path))
@_template_dir_option
def templates_add(name: str, strokes: Path, folder: Path | None) -> None:
    """Add every stroke of the strokes file STROKES as a template of motion NAME."""
    from .sketch.strokes import load_strokes
    from .sketch.templates import add_template, user_dir
    from .types import RECOGNIZED_MOTIONS

    if name not in RECOGNIZED_MOTIONS:
        raise click.BadParameter(f"{name!r}: templates are for {', '.join(RECOGNIZED_MOTIONS)}", param_hint="NAME")
    folder = folder or user_dir()
    for stroke in load_strokes(strokes).strokes:
        click.echo(f"added {add_template(folder, name, stroke.points, stroke.times_ms)}")


@templates.command(name="test")
@click.argument("folder", type=click.Path(path_type=Path))
@click.option("--recognizer", type=click.Choice(["dollar", "protractor"]), default="dollar", show_default=True)
def templates_test(folder: Path, recognizer: str) -> None:
    """Recognise every gesture file under FOLDER (its Name is the expected motion) and report accuracy."""
    from .sketch.gesture_xml import read_folder
    from .sketch.recognize import MotionRecognizer, NoMatchError

    rec = MotionRecognizer(recognizer)
    gestures = read_folder(folder)
    if not gestures:
        raise UsdanimError(f"{folder}: no gesture XML files")
    table: dict[str, dict[str, int]] = {}
    for g in gestures:
        try:
            got = rec.classify(g.points, g.name).motion
        except NoMatchError:
            got = "(no match)"
        table.setdefault(g.label, {}).setdefault(got, 0)
        table[g.label][got] += 1
    correct = sum(row.get(label, 0) for label, row in table.items())
    for label, row in sorted(table.items()):
        total = sum(row.values())
        others = ", ".join(f"{k} {v}" for k, v in sorted(row.items()) if k != label)
        click.echo(f"{label}: {row.get(label, 0)}/{total}" + (f" (as {others})" if others else ""))
    click.echo(f"accuracy: {correct}/{len(gestures)} = {correct / len(gestures):.3f} ({recognizer})")


@cli.command(name="check")
@click.argument("stage", type=click.Path(path_type=Path))
def check_command(stage: Path) -> None:
    """Validate STAGE: every UsdValidation validator plus the usdanim contract; exit 1 on problems."""
    from .usd.check import check_split
    from .usd.read import open_stage

    problems, theirs = check_split(open_stage(stage))
    for p in theirs:
        click.echo(f"warning (in the referenced character asset): {p}", err=True)
    for p in problems:
        click.echo(p)
    if problems:
        click.echo(f"{stage}: {len(problems)} problems", err=True)
        raise SystemExit(1)
    click.echo(f"{stage}: ok")


@cli.command(name="cat")
@click.argument("layer", type=click.Path(path_type=Path))
def cat_command(layer: Path) -> None:
    """Print LAYER (usda or usdc) as usda text."""
    from .usd.text import layer_text

    click.echo(layer_text(layer), nl=False)


@cli.command(name="diff")
@click.argument("a", type=click.Path(path_type=Path))
@click.argument("b", type=click.Path(path_type=Path))
@click.option("--full", is_flag=True, help="Show long arrays and time samples in full.")
def diff_command(a: Path, b: Path, full: bool) -> None:
    """Layer-by-layer unified diff of two stages: two folders, or two root layers (each with every layer it
    composes, paired by relative path: two scene.usda, two shots' NAME.usda); exit 1 when they differ."""
    from .usd.text import diff

    text = diff(a, b, full)
    if text:
        click.echo(text, nl=False)
        raise SystemExit(1)


@cli.command(name="preview")
@click.argument("stage", type=click.Path(path_type=Path))
@click.option("-o", "--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="x.png (the middle frame), x.gif or x.mp4.")  # fmt: skip
@click.option("--proxies", is_flag=True, help="Show the collision proxies instead of the scan.")
@click.option("--every", type=click.IntRange(min=1), default=2, show_default=True, help="Render every N-th frame.")
def preview_command(stage: Path, out: Path, proxies: bool, every: int) -> None:
    """Render STAGE offscreen: scan (or proxies), stroke paths and the skinned avatar."""
    from .commands.preview import preview

    info(f"preview: {preview(stage, out, proxies, every=every)}")


@cli.command(name="blender")
@click.argument("stage", type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--out",
    "blend",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Save the Blender scene here (.blend).",
)
@click.option(
    "--render",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Render one frame (Workbench, the scan's colours) to this .png.",
)
@click.option("--frame", type=int, default=None, help="The frame to show and render (default: the middle).")
def blender_command(stage: Path, blend: Path | None, render: Path | None, frame: int | None) -> None:
    """Open STAGE in Blender as it should be: guides, 30 fps, the shot's frame range, names kept, a camera on the
    action; save a .blend (-o) and render a frame (--render)."""
    from .commands.blender import open_in_blender

    report = open_in_blender(stage, blend, render, frame)
    info(f"blender: {len(report['objects'])} objects, {report['fps']:g} fps, frames "
         f"{report['frame_range'][0]}-{report['frame_range'][1]}")  # fmt: skip
    for key in ("blend", "render"):
        if key in report:
            info(f"blender: {key} -> {report[key]}")


@cli.command(name="demo")
@click.argument("out", type=click.Path(file_okay=False, path_type=Path), default="demo", required=False)
@click.option("--seed", type=int, default=3, show_default=True)
@click.option("--frames", type=click.IntRange(min=20), default=150, show_default=True)
def demo_command(out: Path, seed: int, frames: int) -> None:
    """The whole pipeline on built-in data: synth → build → sketch (all six motions) → check → preview."""
    from .commands.demo import run_demo

    paths = run_demo(out, seed, frames)
    shot = paths["shot"].resolve()
    click.echo(f"""
The demo shot is ready:
  stage:    {shot}
  scene:    {paths["scene"].resolve()}
  strokes:  {paths["strokes"].resolve()}
  preview:  {paths["png"].resolve()}  and  {paths["video"].resolve()}

Open it:
  usdview:  usdview {shot}
  Blender:  usdanim blender {shot} -o demo.blend   (then open demo.blend; or File > Import >
            Universal Scene Description with "Guide" ticked, and set the scene to 30 fps)
  draw:     usdanim draw {paths["scene"].resolve()} --shot demo
            (a web page: edit the demo's strokes or draw your own on the scan's photos, animate, save)
  check:    usdanim check {shot}
""")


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
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
