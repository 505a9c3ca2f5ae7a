"""Motion recognition: the walk rule, $1 / Protractor over the built-in templates, both drawing directions,
rejection of non-motions, the template files and the $1 paper's accuracy on its own logs."""

from __future__ import annotations

import numpy as np
import pytest
import sketch_sim
from conftest import shared_data

from usdanim.cli import main
from usdanim.sketch.dollar import Recognizer
from usdanim.sketch.dollar_eval import load_logs
from usdanim.sketch.gesture_xml import read_folder, read_gesture, write_gesture
from usdanim.sketch.recognize import MotionRecognizer, NoMatchError, straightness
from usdanim.sketch.template_shapes import builtin_templates
from usdanim.sketch.templates import builtin_dir

MOTIONS = ("walk", "run", "jump", "frontflip", "backflip")


@pytest.mark.parametrize("method", ["dollar", "protractor"])
def test_motion_accuracy_on_simulated_sketches(method):
    """Rotated, scaled, jittered strokes of every motion, both directions, 30–300 points: ≥ 98 % right."""
    rec = MotionRecognizer(method)
    rng = np.random.default_rng(2024)
    right, total, per_motion = 0, 0, {}
    for motion in MOTIONS:
        for leftwards in (False, True):
            for _ in range(40):
                try:
                    got = rec.classify(sketch_sim.stroke(rng, motion, leftwards)).motion
                except NoMatchError:
                    got = None
                total += 1
                right += got == motion
                per_motion.setdefault((motion, leftwards), []).append(got == motion)
    assert right / total >= 0.98, {k: np.mean(v) for k, v in per_motion.items()}
    assert min(np.mean(v) for v in per_motion.values()) >= 0.9  # no motion or direction left behind


@pytest.mark.parametrize("method", ["dollar", "protractor"])
def test_non_motions_are_rejected_with_the_stroke_named(method):
    rec = MotionRecognizer(method)
    rng = np.random.default_rng(5)
    rejected = 0
    for _ in range(100):
        try:
            rec.classify(sketch_sim.scribble(rng), "stroke 3")
        except NoMatchError as err:
            assert str(err).startswith("stroke 3: ")
            rejected += 1
    assert rejected >= 95
    t = np.linspace(0, 2 * np.pi, 100)
    with pytest.raises(NoMatchError, match="closed or coiled"):
        rec.classify(np.stack([np.cos(t), np.sin(t)], 1) * 100 + 300, "stroke 0")


def test_walk_rule_is_arc_length_over_chord():
    line = np.stack([np.linspace(0, 300, 120), np.zeros(120)], 1)
    stair = np.round(np.stack([np.linspace(0, 200, 400), np.linspace(0, 200, 400)], 1))  # pixel staircase, 45°
    assert straightness(line) == pytest.approx(1.0) and straightness(stair) < 1.05
    rec = MotionRecognizer()
    assert rec.classify(stair[::-1]).motion == "walk"
    t = np.linspace(0, 1, 60)
    low_arc = np.stack([300 * t, -0.25 * 300 * 4 * t * (1 - t)], 1)  # arc/chord ≈ 1.15 < 1.2: a walk
    high_arc = np.stack([300 * t, -0.5 * 300 * 4 * t * (1 - t)], 1)
    assert rec.classify(low_arc).motion == "walk"
    assert rec.classify(high_arc).motion == "jump"


def test_leftward_flips_are_mirror_images():
    rec = MotionRecognizer()
    for name, pts in builtin_templates():
        mirrored = pts * np.array([-1.0, 1.0])
        r = rec.classify(mirrored)
        assert r.motion == name.split("-")[0] and r.mirrored
    # a front flip traced backwards moves left with its loop still hanging inside the arc: still a front flip
    shapes = dict(builtin_templates())
    assert rec.classify(shapes["frontflip-01"][::-1]).motion == "frontflip"
    assert rec.classify(shapes["backflip-01"][::-1]).motion == "backflip"


def test_builtin_template_files_are_what_the_generator_makes(tmp_path):
    files = read_folder(builtin_dir())
    made = builtin_templates()
    assert [g.name for g in files] == sorted(name for name, _ in made)
    by_name = dict(made)
    for g in files:
        assert np.allclose(g.points, by_name[g.name], atol=0.006)
    counts = {}
    for g in files:
        counts[g.label] = counts.get(g.label, 0) + 1
    assert set(counts) == {"run", "jump", "frontflip", "backflip"} and min(counts.values()) >= 8


def test_gesture_xml_round_trip_and_bom(tmp_path):
    pts = np.array([[1.5, 2.25], [3, 4], [10, 12]])
    write_gesture(tmp_path / "a.xml", "jump07", pts, np.array([0, 10, 25]))
    g = read_gesture(tmp_path / "a.xml")
    assert g.name == "jump07" and g.label == "jump" and np.allclose(g.points, pts) and np.allclose(g.times, [0, 10, 25])
    bom = tmp_path / "b.xml"
    bom.write_bytes(b"\xef\xbb\xbf" + (tmp_path / "a.xml").read_bytes())
    assert read_gesture(bom).name == "jump07"


def test_templates_cli_add_list_test(tmp_path, capsys):
    import json

    rng = np.random.default_rng(3)
    strokes = [{"points": sketch_sim.stroke(rng, "run", False).tolist()} for _ in range(2)]
    doc = {"format": "usdanim.strokes", "version": 1, "image_size": [1280, 720],
           "camera": {"intrinsics": [[800, 0, 640], [0, 800, 360], [0, 0, 1]],
                      "camera_to_world": np.eye(4).tolist()}, "strokes": strokes}  # fmt: skip
    (tmp_path / "s.json").write_text(json.dumps(doc))
    user = tmp_path / "user"
    assert main(["templates", "add", "run", str(tmp_path / "s.json"), "--dir", str(user)]) == 0
    assert sorted(p.name for p in user.iterdir()) == ["run-01.xml", "run-02.xml"]
    assert main(["templates", "list", "--dir", str(user)]) == 0
    out = capsys.readouterr().out
    assert "user" in out and "run 2" in out
    # `templates test` on a folder of someone's gestures (simulated, not the templates): the accuracy it prints
    # is what the recogniser gives them one by one
    drawn = tmp_path / "drawn"
    drawn.mkdir()
    rec, right = MotionRecognizer("dollar"), 0
    for k, motion in enumerate(m for m in MOTIONS for _ in range(6)):
        points = sketch_sim.stroke(rng, motion, k % 2 == 1)
        write_gesture(drawn / f"{motion}-{k:02d}.xml", motion, points)
        right += rec.classify(points).motion == motion
    assert main(["templates", "test", str(drawn)]) == 0
    assert f"accuracy: {right}/30 = " in capsys.readouterr().out and right >= 28
    assert main(["templates", "add", "dance", str(tmp_path / "s.json"), "--dir", str(user)]) == 2


def test_dollar_paper_accuracy_on_two_subjects():
    """The paper's user-dependent protocol, T = 1: > 97 %."""
    from usdanim.sketch.dollar_eval import load_logs, user_dependent_accuracy

    logs = load_logs(shared_data("dollar1/xml_logs"))
    for method in ("dollar", "protractor"):
        acc = user_dependent_accuracy(logs, 1, 8, method, seed=1, subjects=["s02", "s03"])
        assert acc >= 0.97, (method, acc)


def test_recognizer_returns_label_score_and_full_ranking():
    """A drawn jump (simulated hand, not a template): jump first, its score below a template's own 1.0, and the
    ranking of all four in-air/run labels in falling order."""
    templates = [(name.split("-")[0], p) for name, p in builtin_templates()]
    stroke = sketch_sim.stroke(np.random.default_rng(11), "jump", False)
    for method in ("dollar", "protractor"):
        rec = Recognizer(templates, method)
        itself = rec.recognize(dict(builtin_templates())["jump-03"])
        m = rec.recognize(stroke)
        assert m.label == "jump" and 0.5 < m.score < itself.score == pytest.approx(1.0, abs=0.01)
        assert [label for label, _ in m.ranking][0] == "jump" and len(m.ranking) == 4
        assert sorted({label for label, _ in m.ranking}) == ["backflip", "frontflip", "jump", "run"]
        assert all(a[1] >= b[1] for a, b in zip(m.ranking, m.ranking[1:], strict=False))


@pytest.mark.parametrize("method", ["dollar", "protractor"])
def test_other_peoples_strokes_from_the_dollar_logs(method):
    """Ten other people's strokes (the $1 paper's logs): a caret, drawn as an arc up and down, is a jump; closed
    or crossing figures (circle, rectangle, triangle, star, x, v's retrace, delete mark) are not motions."""
    logs = load_logs(shared_data("dollar1/xml_logs"))
    rec = MotionRecognizer(method)

    def motions(label: str) -> list[str | None]:
        out = []
        for by_label in logs.values():
            for points in by_label.get(label, []):
                try:
                    out.append(rec.classify(points).motion)
                except NoMatchError:
                    out.append(None)
        return out

    carets = motions("caret")
    assert len(carets) > 300 and carets.count("jump") / len(carets) >= 0.9
    closed = [
        m for label in ("circle", "rectangle", "triangle", "star", "x", "v", "delete_mark") for m in motions(label)
    ]
    assert len(closed) > 2000 and closed.count(None) / len(closed) >= 0.97
