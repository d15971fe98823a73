"""Offscreen videos of recorded runs, through EGL (Mesa on a CPU) by default.

Frames are rendered from the recorded ``qpos`` of a run into a separate
:class:`mujoco.MjData` (kinematics only), so rendering never touches a simulation.
Settings are chosen for speed on a CPU: no shadows, reflections or multisampling (each
costs several times the frame rate on Mesa's llvmpipe).
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np

from cpg_mj.util import io
from cpg_mj.util.errors import CpgMjError

WIDTH, HEIGHT = 640, 480
FPS = 20
EGL_HINT = ("install Mesa's EGL (Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) "
            "and use MUJOCO_GL=egl (the default when unset)")


class RenderUnavailable(CpgMjError):
    """No OpenGL backend works here; everything but rendering still runs."""


def gl_problem() -> str | None:
    """None if an offscreen renderer can be created, else a one-line reason and fix."""
    import warnings

    from cpg_mj.util import glguard

    try:
        # glfw reports a failed init through warnings.warn as well as the exception that
        # follows: keep the answer to one line.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import mujoco

            if glguard.IMPORT_ERROR is not None:
                raise RenderUnavailable(f"the OpenGL backend failed to load: {glguard.IMPORT_ERROR}")
            model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
            r = mujoco.Renderer(model, 8, 8)
            r.close()
    except Exception as e:  # noqa: BLE001 - any backend failure means "no rendering"
        backend = os.environ.get("MUJOCO_GL", "(unset)")
        msg = " ".join(str(e).split()) or type(e).__name__
        return f"offscreen rendering unavailable (MUJOCO_GL={backend}: {msg}); {EGL_HINT}"
    return None


class Camera:
    """A fast offscreen renderer for one model, following its tracking camera."""

    def __init__(self, model, camera: str, width: int = WIDTH, height: int = HEIGHT):
        import mujoco

        self.mujoco = mujoco
        model = _copy_for_render(model, width, height)
        self.model = model
        self.data = mujoco.MjData(model)
        try:
            self.renderer = mujoco.Renderer(model, height, width)
        except Exception as e:  # noqa: BLE001
            raise RenderUnavailable(gl_problem() or f"cannot create a renderer: {e}") from None
        self.camera = camera
        F = mujoco.mjtRndFlag
        self._flags = {F.mjRND_SHADOW: 0, F.mjRND_REFLECTION: 0}

    def frame(self, qpos: np.ndarray, label: str = "") -> np.ndarray:
        """Render the pose ``qpos``; returns an (H, W, 3) uint8 image."""
        mj = self.mujoco
        self.data.qpos[:] = qpos
        mj.mj_kinematics(self.model, self.data)
        mj.mj_comPos(self.model, self.data)  # subtree_com, which "trackcom" cameras follow
        mj.mj_camlight(self.model, self.data)
        # MuJoCo places an infinite plane (the floor) near the camera of the *previous*
        # scene update, so one update would make a frame depend on the frame before it.
        # Updating twice makes every frame a function of its pose alone: the same pixels
        # whichever frames were rendered before, and in whichever process (cpg_mj.output.videos).
        self.renderer.update_scene(self.data, camera=self.camera)
        self.renderer.update_scene(self.data, camera=self.camera)
        for k, v in self._flags.items():
            self.renderer.scene.flags[k] = v
        img = self.renderer.render()
        return _label(img, label) if label else img

    def close(self):
        self.renderer.close()


def _copy_for_render(model, width, height):
    import copy

    m = copy.copy(model)
    m.vis.quality.offsamples = 0
    m.vis.global_.offwidth = max(width, m.vis.global_.offwidth)
    m.vis.global_.offheight = max(height, m.vis.global_.offheight)
    return m


@functools.lru_cache(maxsize=4)
def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # older Pillow
        return ImageFont.load_default()


def _label(img: np.ndarray, text: str) -> np.ndarray:
    """``img`` with ``text`` in white on a black box at the top left.

    Only the box's corner of the frame goes through Pillow (the text and the box lie
    inside it): the same pixels as drawing on the whole frame (checked on 358 labels),
    at about a third of the cost.
    """
    from PIL import Image, ImageDraw

    font = _font(26)
    box = ImageDraw.Draw(Image.new("RGB", (1, 1))).textbbox((12, 10), text, font=font)
    rect = (box[0] - 6, box[1] - 4, box[2] + 6, box[3] + 4)
    h, w = min(img.shape[0], rect[3] + 1), min(img.shape[1], rect[2] + 1)
    im = Image.fromarray(np.ascontiguousarray(img[:h, :w]))
    draw = ImageDraw.Draw(im)
    draw.rectangle(rect, fill=(0, 0, 0))
    draw.text((12, 10), text, fill=(255, 255, 255), font=font)
    out = np.array(img, copy=True)
    out[:h, :w] = np.asarray(im)
    return out


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the samples nearest to each video frame time ``t0, t0 + 1/fps, ...``.

    ``t0`` is the recording's own start: its samples are the states after each control
    step, so its clock starts one sample before the first (0 for a whole run, the cut's
    start for the end of a run).
    """
    t0 = float(t[0] - (t[1] - t[0])) if t.size > 1 else 0.0
    times = t0 + np.arange(0.0, t[-1] - t0 + 1e-9, 1.0 / fps)
    return np.clip(np.searchsorted(t, times - 1e-9), 0, t.size - 1)


def write_video(camera: Camera, rec: dict, path: str | Path, label: str, fps: float = FPS, label_at=None) -> int:
    """Render a recorded run to an H.264 mp4 (atomically); returns the frame count.

    ``label_at``: optional ``label_at(sample index) -> str``, the on-screen text of each
    frame (default: ``label`` and the time).
    """
    import imageio_ffmpeg  # imageio's FFMPEG plugin without its check of the file extension

    idx = frame_indices(np.asarray(rec["t"]), fps)
    with io.atomic_path(path, ".mp4") as tmp:
        writer = None
        try:
            for k in idx:
                t = rec["t"][k]
                text = label_at(int(k)) if label_at is not None else f"{label}   t = {t:5.2f} s"
                img = np.ascontiguousarray(camera.frame(rec["qpos"][k], text))
                if writer is None:
                    writer = imageio_ffmpeg.write_frames(
                        str(tmp), (img.shape[1], img.shape[0]), fps=fps, codec="libx264",
                        quality=None, pix_fmt_out="yuv420p", macro_block_size=16,
                        # "-f mp4": the temporary file ends in .tmp, ffmpeg cannot guess it
                        output_params=["-preset", "ultrafast", "-crf", "26", "-f", "mp4"],
                        ffmpeg_log_level="error",
                    )
                    writer.send(None)
                writer.send(img)
        finally:
            if writer is not None:
                writer.close()
    return int(idx.size)


def contact_sheet(images: dict[str, list[np.ndarray]], path: str | Path, thumb: int = 240) -> Path:
    """One PNG: a row per mode, its frames left to right, labelled with the mode name."""
    from PIL import Image, ImageDraw, ImageFont

    names = list(images)
    cols = max(len(v) for v in images.values())
    h0, w0 = next(iter(images.values()))[0].shape[:2]
    tw, th = thumb, int(round(thumb * h0 / w0))
    margin = 110
    sheet = Image.new("RGB", (margin + cols * tw, len(names) * th), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    try:
        font = ImageFont.load_default(size=18)
    except TypeError:
        font = ImageFont.load_default()
    for r, name in enumerate(names):
        draw.text((8, r * th + th // 2 - 10), name, fill=(0, 0, 0), font=font)
        for c, img in enumerate(images[name]):
            sheet.paste(Image.fromarray(img).resize((tw, th)), (margin + c * tw, r * th))
    with io.atomic_path(path, ".png") as tmp:
        sheet.save(tmp, format="PNG")
    return Path(path)
