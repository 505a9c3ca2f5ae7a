"""The built-in motion clips of the avatar: cycles (walk, run, climb) with their stride, and in-air motions
(jump, front flip, back flip) with their state frames. Timing at 30 frames per second.

A cycle's stride is the distance covered by one full cycle (two steps); the composition advances a cycle's
phase by distance / stride, so that planted feet stay where they are. An in-air clip's states are the report's:
anticipate, launch, ascent, (apex), descent, landing, follow-through; ascent and descent are resampled to the
frame counts that gravity gives the sketched path.
"""

from __future__ import annotations

from dataclasses import dataclass

FPS = 30


@dataclass(frozen=True)
class CycleClip:
    """speed m/s; stride m per cycle; duty: share of a cycle a foot is planted; swing: foot lift (m);
    bob: hips up-down (m); lean: forward lean (rad); arm_swing (rad); hip_drop: hips below standing (m)."""

    name: str
    speed: float
    stride: float
    duty: float
    swing: float
    bob: float
    lean: float
    arm_swing: float
    hip_drop: float

    @property
    def cycle_frames(self) -> float:
        return self.stride / self.speed * FPS


@dataclass(frozen=True)
class InAirClip:
    """Frames of the fixed states; rotation: body turns (+1 front flip, −1 back flip, 0 jump); tuck: how far
    the knees pull up in the air (0..1); crouch: hips drop at anticipation and landing (m)."""

    name: str
    anticipate: int
    launch: int
    landing: int
    follow_through: int
    rotation: int
    tuck: float
    crouch: float

    def states(self, ascent: int, descent: int) -> dict[str, tuple[int, int]]:
        """First and last frame (inclusive) of each state for the given ascent and descent lengths."""
        out, f = {}, 0
        order = (("anticipate", self.anticipate), ("launch", self.launch), ("ascent", ascent), ("descent", descent),
                 ("landing", self.landing), ("follow_through", self.follow_through))  # fmt: skip
        for name, n in order:
            out[name] = (f, f + n - 1)
            f += n
        out["apex"] = (out["ascent"][1], out["ascent"][1])
        return out


WALK = CycleClip("walk", speed=1.3, stride=1.2, duty=0.6, swing=0.10, bob=0.025, lean=0.05, arm_swing=0.45,
                 hip_drop=0.05)  # fmt: skip
RUN = CycleClip("run", speed=3.2, stride=2.2, duty=0.36, swing=0.22, bob=0.04, lean=0.22, arm_swing=0.9,
                hip_drop=0.07)  # fmt: skip
CLIMB = CycleClip("climb", speed=0.45, stride=0.6, duty=0.5, swing=0.12, bob=0.0, lean=0.0, arm_swing=0.0,
                  hip_drop=0.25)  # fmt: skip
JUMP = InAirClip("jump", anticipate=8, launch=4, landing=6, follow_through=8, rotation=0, tuck=0.5, crouch=0.2)
FRONTFLIP = InAirClip("frontflip", anticipate=9, launch=4, landing=6, follow_through=9, rotation=1, tuck=1.0,
                      crouch=0.22)  # fmt: skip
BACKFLIP = InAirClip("backflip", anticipate=9, launch=4, landing=6, follow_through=9, rotation=-1, tuck=1.0,
                     crouch=0.22)  # fmt: skip

CYCLES = {c.name: c for c in (WALK, RUN, CLIMB)}
IN_AIR = {c.name: c for c in (JUMP, FRONTFLIP, BACKFLIP)}
