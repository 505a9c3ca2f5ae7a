"""Reading scan folders: names, skipping, and bad input reported as one line with exit status 1."""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from conftest import copy_frames

from usdanim.cli import main
from usdanim.errors import InputError
from usdanim.scan.images import read_image, write_image
from usdanim.scan.reader import ReadOptions, ScanFolder


@pytest.fixture
def small_scan(synth_scan, tmp_path):
    return copy_frames(synth_scan, tmp_path / "scan", 4)


def _fail(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and "Traceback" not in err[0]
    return err[0]


def _colour_agreement(frame, full: np.ndarray, k_depth: np.ndarray) -> float:
    """Mean |difference| between the frame's decoded colour and the stored colour image sampled at the same 3D
    points (depth pixels projected with K_color and K_color_file respectively)."""
    v, u = np.nonzero(frame.depth_raw[::7, ::7] > 0)
    v, u = v * 7, u * 7
    rays = np.stack([u, v, np.ones_like(u)], 1).astype(float)
    points = (np.linalg.inv(k_depth) @ rays.T).T * frame.depth[v, u][:, None]

    def sample(image, K):
        uvw = (K @ points.T).T
        uu, vv = np.round(uvw[:, 0] / uvw[:, 2]).astype(int), np.round(uvw[:, 1] / uvw[:, 2]).astype(int)
        ok = (uu >= 0) & (uu < image.shape[1]) & (vv >= 0) & (vv < image.shape[0])
        return image[vv.clip(0, image.shape[0] - 1), uu.clip(0, image.shape[1] - 1)].astype(float), ok

    a, ok_a = sample(frame.color, frame.K_color)
    b, ok_b = sample(full, frame.K_color_file)
    ok = ok_a & ok_b
    assert ok.sum() > 1000
    return float(np.abs(a[ok] - b[ok]).mean())


def test_reads_frames_colour_decoded_at_scale(small_scan):
    """A 1296×968 JPEG beside 640×480 depth decodes at 1/2 scale (the smallest 1/2^k not below the depth size),
    unresampled, with the K of that size."""
    scan = ScanFolder(small_scan)
    assert len(scan) == 4
    frame = next(scan.iter_frames())
    assert frame.color.shape == (484, 648, 3) and frame.depth_raw.shape == (480, 640)
    assert np.allclose(frame.K_color_file, np.loadtxt(small_scan / "intrinsic" / "intrinsic_color.txt")[:3, :3])
    full = read_image(small_scan / "color" / "0.jpg")
    assert full.shape == (968, 1296, 3)
    # The decoded image and its K see the same colour at the same 3D point as the stored image and its K;
    # a slip of the principal point shows up as texture mismatch (measured: 1.2 grey levels; 2.4 with K_color's
    # centre moved by one pixel).
    good = _colour_agreement(frame, full, scan.K_depth)
    shifted = dataclasses.replace(frame, K_color=frame.K_color + np.array([[0, 0, 1.0], [0, 0, 0], [0, 0, 0]]))
    assert good < 2.0
    assert _colour_agreement(shifted, full, scan.K_depth) > 1.5 * good
    assert frame.depth.dtype == np.float32 and 0.3 < np.median(frame.depth[frame.depth > 0]) < 5.0


def test_colour_decoded_at_the_voxels_detail(small_scan):
    """With ``color_pixel`` (the build passes its voxel size), colour decodes at the smallest size whose pixel at
    depth_max is no larger: ScanNet's colour camera (fx 1170 px at 1296×968) at 5 m needs 250 px of focal length
    for 2 cm, so 1/4 (324×242); 1/2 for 1 cm; full size for 5 mm. The colour still agrees with the stored image."""
    k_file = np.loadtxt(small_scan / "intrinsic" / "intrinsic_color.txt")[:3, :3]
    full = read_image(small_scan / "color" / "0.jpg")
    # mean grey-level differences measured: 1.76, 1.21, 0 (a 4×4 or 2×2 block's average against one pixel)
    for pixel, shape, agree in ((0.02, (242, 324, 3), 2.0), (0.01, (484, 648, 3), 1.5), (0.005, (968, 1296, 3), 0.5)):
        scan = ScanFolder(small_scan, ReadOptions(color_pixel=pixel))
        frame = next(scan.iter_frames())
        assert frame.color.shape == shape
        fx = frame.K_color[0, 0]
        assert np.isclose(fx, k_file[0, 0] * shape[1] / 1296)
        assert fx * pixel / 5.0 >= 1.0 and (shape[1] == 1296 or fx / 2 * pixel / 5.0 < 1.0)  # the coarsest enough
        assert _colour_agreement(frame, full, scan.K_depth) < agree


def test_png_colour_and_no_colour_intrinsics(small_scan):
    """PNG colour goes through OpenImageIO; without intrinsic_color.txt the depth K scaled to the file stands in."""
    for p in sorted((small_scan / "color").iterdir()):
        write_image(p.with_suffix(".png"), read_image(p))
        p.unlink()
    (small_scan / "intrinsic" / "intrinsic_color.txt").unlink()
    frame = next(ScanFolder(small_scan).iter_frames())
    assert frame.color.shape == (480, 640, 3)
    k_depth = np.loadtxt(small_scan / "intrinsic" / "intrinsic_depth.txt")[:3, :3]
    assert np.allclose(frame.K_color, k_depth)
    assert np.isclose(frame.K_color_file[0, 0], k_depth[0, 0] * 1296 / 640)


def test_frame_dash_names_and_frame_step(small_scan):
    for sub, ext in (("color", "jpg"), ("depth", "png"), ("pose", "txt")):
        for p in sorted((small_scan / sub).iterdir()):
            p.rename(p.with_name(f"frame-{int(p.stem):06d}.{ext}"))
    assert len(ScanFolder(small_scan)) == 4
    assert [f[0] for f in ScanFolder(small_scan, ReadOptions(frame_step=2)).frames] == [0, 2]


@pytest.mark.parametrize("lo, hi", [(100.0, 5000.0), (99.5, 4999.5), (0.0, 70000.0), (-3.0, 65535.0), (300.0, 200.0)])
def test_depth_outside_the_range_is_no_depth(lo, hi):
    """Depths under depth_min or over depth_max (fractional bounds in the file's units too), and 65535, read as 0;
    every other value as it is: the compiled pass against numpy's comparisons."""
    from usdanim.scan.decode import in_range

    raw = np.arange(65536, dtype=np.uint16).reshape(256, 256)
    raw[::7] = raw[::7][:, ::-1]  # not in order
    expected = np.where((raw == 65535) | (raw > hi) | (raw < lo), 0, raw)
    got = in_range(raw, lo, hi)
    assert got.dtype == np.uint16 and np.array_equal(got, expected)


def test_invalid_and_missing_frames_are_skipped_and_counted(small_scan):
    (small_scan / "pose" / "1.txt").write_text("\n".join(["-inf -inf -inf -inf"] * 4))
    (small_scan / "depth" / "2.png").unlink()
    scan = ScanFolder(small_scan)
    assert len(scan) == 2
    summary = scan.skipped.summary()
    assert summary.startswith("skipped 2 frames:")
    assert "1 non-finite pose (pose/1.txt)" in summary and "1 missing depth (2)" in summary


def test_missing_folder(capsys, tmp_path):
    line = _fail(capsys, ["build", str(tmp_path / "nope"), "-o", str(tmp_path / "out")])
    assert "nope" in line and "does not exist" in line


def test_no_valid_frame(capsys, small_scan, tmp_path):
    for p in (small_scan / "pose").iterdir():
        p.write_text("\n".join(["-inf -inf -inf -inf"] * 4))
    line = _fail(capsys, ["build", str(small_scan), "-o", str(tmp_path / "out")])
    assert "no valid frame" in line and "4 non-finite pose" in line


def test_missing_intrinsics(capsys, small_scan, tmp_path):
    (small_scan / "intrinsic" / "intrinsic_depth.txt").unlink()
    line = _fail(capsys, ["build", str(small_scan), "-o", str(tmp_path / "out")])
    assert "intrinsic_depth.txt" in line and "missing" in line


@pytest.mark.parametrize(
    "text, words",
    [
        ("1 0 0\n0 1 0\n", "4x4 or 3x3"),
        ("a b c d\n", "not a matrix"),
        ("0 0 320 0\n0 0 240 0\n0 0 1 0\n0 0 0 1", "pinhole"),
    ],
)
def test_malformed_intrinsics(capsys, small_scan, tmp_path, text, words):
    (small_scan / "intrinsic" / "intrinsic_depth.txt").write_text(text)
    line = _fail(capsys, ["build", str(small_scan), "-o", str(tmp_path / "out")])
    assert "intrinsic_depth.txt" in line and words in line


def test_corrupt_png(capsys, small_scan, tmp_path):
    bad = small_scan / "depth" / "2.png"
    bad.write_bytes(bad.read_bytes()[:300])
    line = _fail(capsys, ["build", str(small_scan), "-o", str(tmp_path / "out")])
    assert "depth/2.png" in line and ("corrupt" in line or "cannot read" in line)


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_pngs_read_as_openimageio_reads_them(tmp_path, channels, dtype):
    """PNGs of 1-4 channels at 8 or 16 bits (depth, masks, 7-Scenes' colour) decode as through OpenImageIO: grey and
    RGB by libpng, those with alpha (which OpenImageIO premultiplies) and palette PNGs still by OpenImageIO."""
    from PIL import Image

    from usdanim.scan.images import _read_image

    rng = np.random.default_rng(channels)
    pixels = rng.integers(0, np.iinfo(dtype).max, (37, 53, channels), dtype=np.int64).astype(dtype)
    write_image(tmp_path / "image.png", pixels)
    got = read_image(tmp_path / "image.png")
    assert got.dtype == dtype and np.array_equal(got, _read_image(tmp_path / "image.png"))
    if channels in (1, 3):
        assert np.array_equal(got.reshape(pixels.shape), pixels)
    Image.fromarray(rng.integers(0, 4, (9, 11), dtype=np.uint8), "P").save(tmp_path / "palette.png")
    assert np.array_equal(read_image(tmp_path / "palette.png"), _read_image(tmp_path / "palette.png"))


def test_a_corrupt_png_is_one_line_naming_the_file_and_libpng_says_nothing(tmp_path):
    """Cut short, a byte changed inside its pixels or in its header, or a text chunk with a wrong checksum (which
    libpng only warns of, on stderr): InputError naming the file, and nothing on the process's stderr (libpng, under
    both decoders, prints there); a missing file too."""
    import subprocess
    import sys

    write_image(tmp_path / "depth.png", np.arange(64 * 48, dtype=np.uint16).reshape(48, 64))
    data = (tmp_path / "depth.png").read_bytes()
    idat = data.index(b"IDAT")
    text = (5).to_bytes(4, "big") + b"tEXtab\x00cd" + b"\x00\x00\x00\x00"  # a text chunk with a wrong checksum
    broken = {"cut.png": data[: idat + 40], "pixels.png": data[: idat + 30] + b"0123" + data[idat + 34 :],
              "colour-type.png": data[:25] + b"\x01" + data[26:], "text.png": data[:33] + text + data[33:]}  # fmt: skip
    for name, content in broken.items():
        (tmp_path / name).write_bytes(content)
    script = (
        "import sys\n"
        "from usdanim.errors import InputError\n"
        "from usdanim.scan.images import read_image\n"
        "for path in sys.argv[1:]:\n"
        "    try:\n"
        "        read_image(path)\n"
        "    except InputError as exc:\n"
        "        print(exc)\n"
    )
    paths = [str(tmp_path / name) for name in [*broken, "missing.png"]]
    out = subprocess.run([sys.executable, "-c", script, *paths], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stderr == "", out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 5
    for line, path in zip(lines[:4], paths, strict=False):
        assert line.startswith(path) and "corrupt image" in line, line
    assert "missing.png" in lines[4] and "cannot read image" in lines[4]


def test_corrupt_png_can_be_skipped(small_scan):
    bad = small_scan / "depth" / "2.png"
    bad.write_bytes(bad.read_bytes()[:300])
    scan = ScanFolder(small_scan, ReadOptions(skip_corrupt=True))
    assert len(list(scan.iter_frames())) == 3
    assert "corrupt depth (depth/2.png)" in scan.skipped.summary()


def test_depth_in_metres_is_caught(capsys, small_scan, tmp_path):
    for p in (small_scan / "depth").iterdir():
        mm = read_image(p)
        write_image(p, np.round(mm / 1000.0).astype(np.uint16))
    line = _fail(capsys, ["build", str(small_scan), "-o", str(tmp_path / "out")])
    assert "wrong unit" in line and "--depth-scale" in line


def test_pose_of_wrong_shape(capsys, small_scan, tmp_path):
    (small_scan / "pose" / "1.txt").write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n")
    line = _fail(capsys, ["build", str(small_scan), "-o", str(tmp_path / "out")])
    assert "pose/1.txt" in line and "4x4" in line


def test_failed_build_leaves_existing_output_untouched(capsys, small_scan, tmp_path):
    out = tmp_path / "out"
    assert main(["build", str(small_scan), "-o", str(out), "--voxel-size", "0.05"]) == 0
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    (small_scan / "pose" / "1.txt").write_text("1 0 0\n")
    assert main(["build", str(small_scan), "-o", str(out)]) == 1
    after = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert before == after
    assert [p.name for p in tmp_path.iterdir() if "partial" in p.name] == []


@pytest.mark.parametrize("decoders", [1, 3])
def test_process_and_thread_decoding_give_the_same_frames(synth_scan, decoders):
    """In order and the same, however many decoding processes fill the ring (3 with a ring of 4 slots: each slot
    rewritten while the others are still being decoded)."""
    scan = ScanFolder(synth_scan)
    by_thread = list(scan.iter_frames(processes=False))
    by_process = list(ScanFolder(synth_scan).iter_frames(processes=True, prefetch=4, decoders=decoders))
    assert [f.index for f in by_thread] == [f.index for f in by_process] == [f[0] for f in scan.frames]
    assert sum(f.detections is not None for f in by_thread) > len(by_thread) // 2
    for a, b in zip(by_thread, by_process, strict=True):
        assert np.array_equal(a.depth_raw, b.depth_raw) and np.array_equal(a.color, b.color)
        assert np.array_equal(a.pose, b.pose)
        assert (a.detections is None) == (b.detections is None)
        if a.detections is not None:
            assert np.array_equal(a.detections.mask, b.detections.mask)
            assert a.detections.detections == b.detections.detections
            # each value's pixels, counted in the decoding process, are those of the mask the step gets
            assert np.array_equal(b.detections.areas, np.bincount(b.detections.mask.ravel(), minlength=256))


def _frames_in_a_daemon(scan_dir, out):
    try:
        frames = ScanFolder(scan_dir).iter_frames(processes=True, prefetch=3)
        out.send(("first", next(frames).index))
        out.send(("rest", [f.index for f in frames]))
        frames = ScanFolder(scan_dir).iter_frames(processes=True, prefetch=3)
        next(frames)
        out.send(("decoders", [c.pid for c in multiprocessing.active_children()]))
        os.kill(os.getpid(), signal.SIGKILL)  # its decoders are left without their parent
    except BaseException as exc:  # noqa: BLE001 - reported to the test
        out.send(("error", f"{type(exc).__name__}: {exc}"))


def test_decoding_processes_in_a_daemonic_process(synth_scan):
    """A Dask worker is a daemonic process by default (``dask worker`` on another machine), which multiprocessing
    refuses children: a long scan built there must still decode in worker processes. When such a process is
    killed mid-scan, its decoders end too, not wait for ever."""
    import time

    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_frames_in_a_daemon, args=(synth_scan, send), daemon=True)
    child.start()

    def message():
        assert receive.poll(120), "no word from the daemonic process"
        got = receive.recv()
        assert got[0] != "error", got[1]
        return got

    first, rest, decoders = message(), message(), message()
    assert first[0] == "first" and rest[0] == "rest" and decoders[0] == "decoders", (first, rest, decoders)
    assert [first[1], *rest[1]] == [f[0] for f in ScanFolder(synth_scan).frames]
    assert len(decoders[1]) == 2
    child.join(60)
    deadline = time.monotonic() + 20
    alive = decoders[1]
    while alive and time.monotonic() < deadline:
        alive = [pid for pid in alive if _running(pid)]
        time.sleep(0.2)
    for pid in alive:  # not to leave them behind when the test fails
        os.kill(pid, signal.SIGKILL)
    assert not alive, f"decoders {alive} outlived their killed parent"


def _running(pid: int) -> bool:
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = Path(f"/proc/{pid}/stat")
    return not (status.exists() and status.read_text().split()[2] == "Z")


def test_process_decoding_reports_corrupt_files(small_scan):
    bad = small_scan / "color" / "2.jpg"
    bad.write_bytes(bad.read_bytes()[:200])
    with pytest.raises(InputError, match="color/2.jpg"):
        list(ScanFolder(small_scan).iter_frames(processes=True))
    scan = ScanFolder(small_scan, ReadOptions(skip_corrupt=True))
    assert len(list(scan.iter_frames(processes=True))) == 3
    assert "corrupt colour (color/2.jpg)" in scan.skipped.summary()
