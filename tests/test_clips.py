"""The built-in clips read as the motion: feet alternate, arms counter-swing, a walk keeps its stride."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation as R

from usdanim.anim.clips import RUN, WALK
from usdanim.anim.compose import Segment
from usdanim.anim.kinematics import forward
from usdanim.anim.sequence import compose
from usdanim.anim.skeleton import skeleton


def _joints(anim, names):
    s = skeleton()
    idx = [s.index(n) for n in names]
    return np.array([forward(s, R.from_quat(anim.rotations[f]), anim.root[f])[1][idx] for f in range(anim.frames)])


G = 9.81


def _leg_length() -> float:
    """Hip joint to ankle at rest, m: the length the Froude number of a gait is taken over."""
    s = skeleton()
    rest = s.rest_world()
    return float(rest[s.index("LeftUpLeg"), 1] - rest[s.index("LeftFoot"), 1])


def _plants(foot: np.ndarray) -> list[np.ndarray]:
    """Runs of frames where the foot (frames × 3) is down and still: within 2 cm of its lowest and < 0.3 m/s."""
    speed = np.linalg.norm(np.diff(foot, axis=0), axis=1) * 30
    idx = np.nonzero((foot[1:, 1] < foot[:, 1].min() + 0.02) & (speed < 0.3))[0] + 1
    return [g for g in np.split(idx, np.nonzero(np.diff(idx) > 1)[0] + 1) if len(g) >= 2]


def _gait(motion: str, length: float) -> tuple[float, float]:
    """A straight ``motion`` over ``length`` metres: (speed m/s, Froude number v² / (g · leg)); asserts that the
    hips travel, from one plant of the left foot to its next, as far as that foot moved between them (no
    sliding), and that each plant holds the foot in place."""
    path = np.stack([np.zeros(40), np.zeros(40), np.linspace(0.0, length, 40)], 1)
    anim = compose([Segment(motion, path)])
    foot = _joints(anim, ["LeftFoot"])[:, 0]
    plants = _plants(foot)
    steady = 0
    for a, b in zip(plants[:-1], plants[1:], strict=True):
        assert np.ptp(foot[a, 2]) < 0.03  # held while planted
        if a[0] > 10 and b[-1] < anim.frames - 10:  # not the first step from standing nor the last onto the end
            step = foot[b[0], 2] - foot[a[0], 2]
            assert anim.root[b[0], 2] - anim.root[a[0], 2] == pytest.approx(step, abs=0.05)
            steady += 1
    assert steady >= 1
    speed = length / (anim.frames / 30)
    return speed, speed**2 / (G * _leg_length())


def test_walk_and_run_speeds_are_human_gaits():
    """By dynamic similarity (Alexander), people walk at Froude numbers 0.1-0.5 and change to running about
    0.5; our walk and run fall on their sides of it, whatever speeds the clips were given."""
    walk_speed, walk_froude = _gait("walk", 5.0)
    run_speed, run_froude = _gait("run", 6.0)
    assert 0.1 < walk_froude < 0.5 < run_froude < 3.0
    assert run_speed > 1.8 * walk_speed


def test_walk_alternates_feet_and_counter_swings_arms():
    path = np.stack([np.zeros(40), np.zeros(40), np.linspace(0.0, 5.0, 40)], 1)  # along +Z
    anim = compose([Segment("walk", path)])
    j = _joints(anim, ["LeftFoot", "RightFoot", "LeftHand", "RightHand"])
    rel = j[:, :, 2] - anim.root[:, None, 2]  # forward offsets from the hips
    steady = slice(10, anim.frames - 10)
    left_foot, right_foot, left_hand, right_hand = (rel[steady, k] for k in range(4))
    assert np.corrcoef(left_foot, right_foot)[0, 1] < -0.5  # feet alternate
    assert np.corrcoef(left_foot, left_hand)[0, 1] < -0.3  # each arm swings against its leg
    assert np.corrcoef(left_hand, right_hand)[0, 1] < -0.3
    # the left foot lands as often as its plants, one stride apart, cover the 5 m
    plants = _plants(j[:, 0])
    strides = np.diff([j[g[0], 0, 2] for g in plants])
    assert len(plants) - 1 == pytest.approx(5.0 / np.median(strides), abs=1.0)


def test_run_is_faster_with_flight_phases():
    path = np.stack([np.linspace(0.0, 6.0, 40), np.zeros(40), np.zeros(40)], 1)
    anim = compose([Segment("run", path)])
    j = _joints(anim, ["LeftFoot", "RightFoot"])
    airborne = (j[:, :, 1] > j[:, :, 1].min() + 0.02).all(axis=1)
    assert airborne[5:-5].mean() > 0.1  # both feet off the ground part of each stride
    assert RUN.stride > WALK.stride
