"""``usdanim draw`` speed, in Debian's headless Chromium (software WebGL2, no GPU) on this machine:

- stroke release → label shown (the page's own clock: pointer release to the list updated), the six demo strokes
  dragged on the 3D view; goal < 100 ms. Baseline: the same strokes recognised and cast in process (no HTTP).
- Animate → first frame playing, six strokes; goal < 3 s. Baseline: ``usdanim sketch``'s steps in process.
- orbiting the 3D view: ms per rendered view while it moves; goal ≥ 15 fps. Baseline: a cleared canvas.

    python bench/bench_draw.py [STAGE_DIR SCAN_DIR]

Without arguments a 40-frame synth room is made and built first.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import describe

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def main() -> None:
    from draw_helpers import chrome_driver, drag, wait_for
    from pxr import UsdGeom

    from usdanim.commands.demo_strokes import demo_strokes
    from usdanim.commands.shot import compose_shot, stroke_motion
    from usdanim.draw.launch import prepare
    from usdanim.draw.server import DrawServer, bind
    from usdanim.usd.read import open_stage

    with tempfile.TemporaryDirectory() as tmp:
        if len(sys.argv) > 2:
            stage_dir, scan = Path(sys.argv[1]), Path(sys.argv[2])
        else:
            from usdanim.commands.build import build
            from usdanim.synth.generate import SynthOptions, synthesize

            print("making a 40-frame synth room and building it ...", flush=True)
            scan = Path(tmp) / "scan"
            synthesize(scan, SynthOptions(seed=3, frames=40))
            stage_dir = build(scan, Path(tmp) / "stage").parent
        t = time.perf_counter()
        state = prepare(stage_dir / "scene.usda", "bench", scan=scan)
        start_up = time.perf_counter() - t
        server = DrawServer(state, bind("127.0.0.1", 0))
        server.start()
        session = state.session
        stage = open_stage(stage_dir / "scene.usda")
        pts = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/World/Room/Floor")).GetPointsAttr().Get())
        strokes = demo_strokes(session.rays, pts[:, [0, 2]].min(0), pts[:, [0, 2]].max(0)).strokes
        # baselines in process
        t = time.perf_counter()
        trajectories = [stroke_motion(session.recognizer, session.rays, s, "bench")[0] for s in strokes]
        per_stroke = (time.perf_counter() - t) / len(strokes) * 1000
        t = time.perf_counter()
        compose_shot(trajectories)
        compose_s = time.perf_counter() - t
        driver = chrome_driver(fast_input=False)
        try:
            t = time.perf_counter()
            driver.get(server.url)
            wait_for(driver, "window.usdanim && window.usdanim.stats.ready", 60)
            page_s = time.perf_counter() - t
            driver.execute_script("document.querySelector('#filmstrip .view3d').click()")
            canvas = driver.find_element("id", "ink")
            for k, s in enumerate(strokes):
                drag(driver, canvas, s.points)
                wait_for(driver, f"window.usdanim.stats.labelMs.length === {k + 1}")
            labels = driver.execute_script("return window.usdanim.stats.labelMs")
            driver.find_element("id", "animate").click()
            animate_ms = wait_for(driver, "window.usdanim.stats.animateMs", 60)
            driver.execute_script("window.usdanim.playing = false")
            orbit_ms = statistics.median(driver.execute_script("return window.usdanimOrbitBench(10)") for _ in range(3))
            clear_ms = driver.execute_script("""
                const gl = document.getElementById('gl').getContext('webgl2'), px = new Uint8Array(4);
                const t = performance.now();
                for (let i = 0; i < 30; i++) {
                  gl.clear(gl.COLOR_BUFFER_BIT);
                  gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
                }
                return (performance.now() - t) / 30;""")  # fmt: skip
        finally:
            driver.quit()
            server.stop()
    print(f"machine: {describe()}; browser: Debian chromium headless, SwiftShader (software WebGL2)")
    print(f"server start-up (stage, photos, ray casting, display meshes): {start_up:.2f} s; page ready {page_s:.2f} s")
    print(f"stroke release -> label shown: median {statistics.median(labels):.0f} ms, max {max(labels):.0f} ms "
          f"(goal < 100 ms); baseline recognise + cast in process {per_stroke:.0f} ms per stroke "
          f"(ratio {statistics.median(labels) / per_stroke:.1f})")  # fmt: skip
    print(f"Animate (6 strokes) -> first frame playing: {animate_ms / 1000:.2f} s (goal < 3 s); baseline compose "
          f"in process {compose_s:.2f} s (ratio {animate_ms / 1000 / compose_s:.1f})")  # fmt: skip
    print(f"orbiting the 3D view: {orbit_ms:.0f} ms per view = {1000 / orbit_ms:.0f} fps (goal >= 15 fps); "
          f"baseline a cleared canvas {clear_ms:.1f} ms (ratio {orbit_ms / max(clear_ms, 1e-3):.0f})")  # fmt: skip


if __name__ == "__main__":
    main()
