"""What a video costs: wall seconds per second of video, and rendering and encoding per frame
(``cpg-mj bench``'s video line)."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

PER_FRAME_SAMPLE = 200
"""Frames over which rendering and encoding are timed separately."""


def video_cost(robot: str, seconds: float) -> dict:
    """Video cost: wall seconds per second of 640x480 video (simulate, render and encode one run)
    and, separately, milliseconds per frame of rendering and of encoding (first
    :data:`PER_FRAME_SAMPLE` frames)."""
    import imageio_ffmpeg

    from cpg_mj.network.modes import NAMED_MODES
    from cpg_mj.output import render
    from cpg_mj.robots.registry import get_robot
    from cpg_mj.sim.config import SimConfig
    from cpg_mj.sim.simulation import simulate
    from cpg_mj.util import io

    problem = render.gl_problem()
    if problem:
        raise render.RenderUnavailable(problem)
    spec = get_robot(robot)
    t = time.perf_counter()
    rec = simulate(SimConfig(robot=robot, seconds=seconds), [NAMED_MODES["trot"]], [0])[0]
    cam = render.Camera(spec.load_model(), spec.camera)
    try:
        with tempfile.TemporaryDirectory() as d:
            render.write_video(cam, rec, Path(d) / "bench.mp4", "trot")
            wall = (time.perf_counter() - t) / seconds
            idx = render.frame_indices(np.asarray(rec["t"]), render.FPS)[:PER_FRAME_SAMPLE]
            t = time.perf_counter()
            frames = [np.ascontiguousarray(cam.frame(rec["qpos"][k], f"trot   t = {rec['t'][k]:5.2f} s")) for k in idx]
            t_render = time.perf_counter() - t
            t = time.perf_counter()
            with io.atomic_path(Path(d) / "encode.mp4", ".mp4") as tmp:  # write_video's encoder settings
                writer = imageio_ffmpeg.write_frames(
                    str(tmp), (render.WIDTH, render.HEIGHT), fps=render.FPS, codec="libx264",
                    quality=None, pix_fmt_out="yuv420p", macro_block_size=16,
                    output_params=["-preset", "ultrafast", "-crf", "26", "-f", "mp4"], ffmpeg_log_level="error")
                writer.send(None)
                for f in frames:
                    writer.send(f)
                writer.close()
            t_encode = time.perf_counter() - t
    finally:
        cam.close()
    n = len(frames)
    return {"wall_s_per_s": wall, "render_ms_per_frame": 1e3 * t_render / n, "encode_ms_per_frame": 1e3 * t_encode / n,
            "frames_timed": n, "lp_num_threads": os.environ.get("LP_NUM_THREADS")}
