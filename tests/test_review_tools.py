"""check, cat, diff and preview on real stages."""

from __future__ import annotations

import shutil

import numpy as np
from pxr import Sdf

from usdanim.cli import main
from usdanim.scan.images import read_image
from usdanim.usd.check import check
from usdanim.usd.read import open_stage


def test_check_passes_a_built_stage_and_names_what_is_wrong(built_scene, tmp_path, capsys):
    assert main(["check", str(built_scene / "scene.usda")]) == 0
    assert capsys.readouterr().out.strip() == f"{built_scene / 'scene.usda'}: ok"
    broken = tmp_path / "broken"
    shutil.copytree(built_scene, broken)
    layer = Sdf.Layer.FindOrOpen(str(broken / "layers" / "planes.usda"))
    layer.timeCodesPerSecond = 24
    layer.Save()
    objects = Sdf.Layer.FindOrOpen(str(broken / "layers" / "objects.usda"))
    first = objects.GetPrimAtPath("/World/Objects").nameChildren[0]
    first.properties["userProperties:semanticClass"].default = ""
    stray = Sdf.CreatePrimInLayer(objects, "/World/Objects/stray_00")  # an object with neither scan nor proxy
    stray.specifier, stray.typeName = Sdf.SpecifierDef, "Xform"
    objects.Save()
    problems = check(open_stage(broken / "scene.usda"))
    assert any(p.startswith("/World/Objects/stray_00: neither its scan faces") for p in problems), problems
    assert any("planes.usda: timeCodesPerSecond is 24" in p for p in problems), problems
    assert any(p.startswith(f"/World/Objects/{first.name}: no userProperties:semanticClass") for p in problems)
    assert main(["check", str(broken / "scene.usda")]) == 1


def test_check_catches_bad_skinning(demo_shot, tmp_path):
    shot, _ = demo_shot
    copy = tmp_path / "stage"
    shutil.copytree(shot.parents[1], copy, ignore=shutil.ignore_patterns("*.usdc"))
    shutil.copy(shot.parents[1] / "layers" / "scan.usdc", copy / "layers" / "scan.usdc")
    anim = Sdf.Layer.FindOrOpen(str(copy / "shots" / "demo" / "animation.usda"))
    attr = anim.GetAttributeAtPath("/World/Avatar/Body.primvars:skel:jointIndices")
    values = list(attr.default)
    values[1] = values[0]  # vertex 0 lists one joint twice
    attr.default = values[:-2]  # and the array is two values short
    anim.Save()
    problems = check(open_stage(copy / "shots" / "demo.usda"))
    assert any("/World/Avatar/Body: jointIndices has" in p for p in problems), problems


def test_cat_renders_usdc_as_text(built_scene, capsys):
    assert main(["cat", str(built_scene / "layers" / "scan.usdc")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("#usda 1.0") and 'def Mesh "Mesh"' in out
    # the text is the layer: imported back, it holds the same meshes, points and colours
    again = Sdf.Layer.CreateAnonymous(".usda")
    assert again.ImportFromString(out)
    original = Sdf.Layer.FindOrOpen(str(built_scene / "layers" / "scan.usdc"))
    for path in ("/World/Scan/Mesh", *(f"{p.path}" for p in original.GetPrimAtPath("/World/Objects").nameChildren)):
        for name in ("points", "faceVertexIndices", "primvars:displayColor"):
            prim = original.GetPrimAtPath(path)
            mesh_path = path if prim.typeName == "Mesh" else f"{path}/{prim.name}_scan"
            a = original.GetAttributeAtPath(f"{mesh_path}.{name}").default
            b = again.GetAttributeAtPath(f"{mesh_path}.{name}").default
            assert len(a) > 0 and list(a) == list(b), (mesh_path, name)


def test_diff_is_empty_for_identical_builds_and_summarises_changes(built_scene, tmp_path, capsys):
    copy = tmp_path / "copy"
    shutil.copytree(built_scene, copy)
    assert main(["diff", str(built_scene), str(copy)]) == 0
    assert capsys.readouterr().out == ""
    layer = Sdf.Layer.FindOrOpen(str(copy / "layers" / "planes.usda"))
    subset = layer.GetPrimAtPath("/World/Scan/Mesh/floor")
    subset.properties["indices"].default = list(subset.properties["indices"].default)[:-5]
    layer.Save()
    assert main(["diff", str(built_scene), str(copy)]) == 1
    out = capsys.readouterr().out
    assert "--- a/layers/planes.usda" in out and "+++ b/layers/planes.usda" in out
    assert "values, sha1" in out and len(out) < 5000  # the long index array is summarised
    assert (
        main(["diff", "--full", str(built_scene / "layers" / "planes.usda"), str(copy / "layers" / "planes.usda")]) == 1
    )
    assert len(capsys.readouterr().out) > 5000


def test_diff_of_two_root_layers_compares_their_whole_layer_stacks(built_scene, demo_shot, tmp_path, capsys):
    copy = tmp_path / "copy"
    shutil.copytree(built_scene, copy)
    assert main(["diff", str(built_scene / "scene.usda"), str(copy / "scene.usda")]) == 0
    assert capsys.readouterr().out == ""
    layer = Sdf.Layer.FindOrOpen(str(copy / "layers" / "planes.usda"))
    layer.pseudoRoot.SetInfo("upAxis", "Z")  # only a sublayer differs, not the roots
    layer.Save()
    del layer
    assert (copy / "scene.usda").read_bytes() == (built_scene / "scene.usda").read_bytes()
    assert main(["diff", str(built_scene / "scene.usda"), str(copy / "scene.usda")]) == 1
    out = capsys.readouterr().out
    assert "--- a/layers/planes.usda" in out and '+    upAxis = "Z"' in out and "scene.usda" not in out
    # a sublayer missing on one side is a difference too
    (copy / "layers" / "objects.usda").unlink()
    assert main(["diff", str(built_scene / "scene.usda"), str(copy / "scene.usda")]) == 1
    assert "+++ /dev/null" in capsys.readouterr().out
    # two shots' roots: their strokes, animation and the scene beneath them (../scene.usda)
    shot, _ = demo_shot
    other = tmp_path / "other"
    shutil.copytree(shot.parent.parent, other)
    strokes = Sdf.Layer.FindOrOpen(str(other / "shots" / "demo" / "strokes.usda"))
    strokes.GetPrimAtPath("/World/Sketch/Stroke_00").attributes["usdanim:score"].default = 0.5
    strokes.Save()
    del strokes
    assert main(["diff", str(shot), str(other / "shots" / "demo.usda")]) == 1
    out = capsys.readouterr().out
    assert "--- a/demo/strokes.usda" in out and "custom float usdanim:score = 0.5" in out and "scene.usda" not in out


def test_preview_renders_the_shot(demo_shot, tmp_path):
    from usdanim.commands.preview import preview

    png = preview(demo_shot[0], tmp_path / "p.png", size=(320, 180), max_faces=20000)
    img = read_image(png)
    assert img.shape[:2] == (180, 320)
    # not blank: the scan's colours and the orange avatar are in it
    assert img.std() > 20
    orange = (img[..., 0] > 150) & (img[..., 1] > 60) & (img[..., 1] < 160) & (img[..., 2] < 90)
    assert orange.sum() > 20
    assert np.unique(img.reshape(-1, img.shape[-1]), axis=0).shape[0] > 500


def test_tools_report_non_usd_files_in_one_line(tmp_path, capsys):
    bad = tmp_path / "notes.json"
    bad.write_text("{}")
    for argv in (["cat", str(bad)], ["check", str(bad)], ["preview", str(bad), "-o", str(tmp_path / "x.png")]):
        assert main(argv) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"usdanim: error: {bad}: ") and "Traceback" not in err[0]
