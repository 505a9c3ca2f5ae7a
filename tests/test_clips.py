"""The built-in clips read as the motion: feet alternate, arms counter-swing, a walk keeps its stride."""

from __future__ import annotations

import numpy as np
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
    # one cycle per stride: the left foot lands about 5 m / stride times
    lifts = np.diff((j[:, 0, 1] > j[:, 0, 1].min() + 0.03).astype(int))
    assert abs((lifts == 1).sum() - 5.0 / WALK.stride) <= 1.5
    assert 1.1 < 5.0 / (anim.frames / 30) < 1.5  # walking speed, m/s


def test_run_is_faster_with_flight_phases():
    path = np.stack([np.linspace(0.0, 6.0, 40), np.zeros(40), np.zeros(40)], 1)
    anim = compose([Segment("run", path)])
    assert 2.5 < 6.0 / (anim.frames / 30) < 3.8
    j = _joints(anim, ["LeftFoot", "RightFoot"])
    airborne = (j[:, :, 1] > j[:, :, 1].min() + 0.02).all(axis=1)
    assert airborne[5:-5].mean() > 0.1  # both feet off the ground part of each stride
    assert RUN.stride > WALK.stride
