"""Type aliases and option sets shared by the sketch and animation steps."""

from __future__ import annotations

from typing import Literal, get_args

Motion = Literal["walk", "run", "climb", "jump", "frontflip", "backflip"]
MOTIONS: tuple[str, ...] = get_args(Motion)
GROUND_MOTIONS: tuple[str, ...] = ("walk", "run", "climb")
IN_AIR_MOTIONS: tuple[str, ...] = ("jump", "frontflip", "backflip")
# Motions the template recognizer decides between (walk is found by straightness, climb by the 3D path).
RECOGNIZED_MOTIONS: tuple[str, ...] = ("run", "jump", "frontflip", "backflip")
Recognizer = Literal["dollar", "protractor"]
