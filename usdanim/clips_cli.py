"""``usdanim clips``: the captured motion clip library (import BVH / UsdSkel clips, list what each motion uses)."""

from __future__ import annotations

from pathlib import Path

import click

from .types import MOTIONS

_folder_option = click.option(
    "--folder", type=click.Path(file_okay=False, path_type=Path), default=None,
    help="User clip folder (default: $USDANIM_CLIPS or ~/.local/share/usdanim/clips).")  # fmt: skip


def _range(value: str | None) -> tuple[int, int] | None:
    if value is None:
        return None
    first, sep, last = value.partition(":")
    if not sep or not first.strip().isdigit() or not last.strip().isdigit():
        raise click.BadParameter(f"{value!r}: give A:B, the first and last source frame (0-based)",
                                 param_hint="--range")  # fmt: skip
    return int(first), int(last)


@click.group(name="clips")
def clips() -> None:
    """Captured motion clips (BVH, UsdSkel) retargeted onto the avatar: import, list."""


@clips.command(name="import")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--motion", type=click.Choice(MOTIONS), required=True, help="The motion this clip plays.")
@click.option("--range", "frames", default=None, help="A:B — only source frames A to B (0-based, inclusive).")
@click.option("--name", default=None, help="Clip name (default: the file's name).")
@_folder_option
def clips_import(file: Path, motion: str, frames: str | None, name: str | None, folder: Path | None) -> None:
    """Import FILE (.bvh, .usd, .usda, .usdc, .usdz) as the clip for MOTION in the user's clip folder."""
    from .anim.mocap.library import make_clip, save_clip, user_dir
    from .progress import info

    clip = make_clip(file, motion, _range(frames), name)
    path = save_clip(clip, folder or user_dir())
    info(f"clips: {file.name} -> {path}")
    click.echo(_describe(clip))


def _describe(clip) -> str:
    seconds = len(clip.root) / clip.fps
    if clip.cyclic:
        return (f"{clip.motion}: {clip.name} ({clip.source} frames {clip.frames_used[0]}-{clip.frames_used[1]}): "
                f"loop {len(clip.root)} frames at {clip.fps:.0f} fps ({seconds:.2f} s), stride {clip.stride:.2f} m, "
                f"speed {clip.speed:.2f} m/s, feet planted {100 * clip.contacts.mean():.0f} %")  # fmt: skip
    st = clip.states
    if clip.motion == "climb":
        return (f"climb: {clip.name} ({clip.source} frames {clip.frames_used[0]}-{clip.frames_used[1]}): "
                f"{len(clip.root)} frames at {clip.fps:.0f} fps; a climb up of {clip.apex_height:.2f} m "
                f"(climbs {0.5 * clip.apex_height:.2f}-{1.6 * clip.apex_height:.2f} m onto a top; other climbs hang "
                f"on their wall, procedurally), climbing frames {st['climb'][0]}-{st['climb'][1]}")  # fmt: skip
    flight = (st["descent"][1] - st["ascent"][0] + 1) / clip.fps
    return (f"{clip.motion}: {clip.name} ({clip.source} frames {clip.frames_used[0]}-{clip.frames_used[1]}): "
            f"{len(clip.root)} frames at {clip.fps:.0f} fps; take-off {st['ascent'][0]}, apex {st['ascent'][1]}, "
            f"landing {st['landing'][0]}; flight {flight:.2f} s, apex {clip.apex_height:.2f} m")  # fmt: skip


@clips.command(name="list")
@_folder_option
def clips_list(folder: Path | None) -> None:
    """What each motion plays: the user's clip, the default library's, or the procedural clip."""
    from .anim.mocap.library import builtin_dir, library, user_dir

    folder = folder or user_dir()
    default, user = library([builtin_dir()]), library([folder]) if folder.is_dir() else {}
    for motion in MOTIONS:
        if motion in user:
            click.echo(f"{_describe(user[motion])}  [user: {folder}]")
        elif motion in default:
            click.echo(f"{_describe(default[motion])}  [default library]")
        else:
            click.echo(f"{motion}: procedural (no captured clip; import one with usdanim clips import FILE "
                       f"--motion {motion})")  # fmt: skip
