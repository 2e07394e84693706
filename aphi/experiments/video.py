"""``aphi run SCENARIO --video``: the in-process run rendered offscreen with MuJoCo to DIR/run.mp4.

One frame every ``FRAME_PERIODS`` control periods (25 frames per simulated second at T_s = 4 ms,
played at 25 fps: the video lasts as long as the run), from a camera that follows the tool tip,
with the true contact force on the robot drawn as an arrow at the tip (red, 0.05 m/N) and the
simulated time, phase and force written on the frame.  Rendering uses MuJoCo's offscreen
context (MUJOCO_GL=egl by default: software EGL works on machines without a display), encoding
imageio-ffmpeg's bundled ffmpeg (H.264, yuv420p).  DIR/video.json: frames, fps, duration and the
render time per frame.  The run itself is unchanged: the renderer only observes the loop.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

FPS = 25
WIDTH, HEIGHT = 512, 384  # multiples of 16 (H.264 macro blocks)
FORCE_SCALE_M_PER_N = 0.05
CAMERA_DISTANCE_M, CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG = 2.2, 60.0, -15.0  # in front of the wall, from -x
VIDEO_FILE, VIDEO_JSON = "run.mp4", "video.json"


class VideoObserver:
    """An observer of the in-process loop (``loop.observers``) writing one frame per
    ``frame_periods`` periods; ``close()`` finishes the file and returns its statistics."""

    def __init__(self, path: str | Path, T_s: float, width: int = WIDTH, height: int = HEIGHT) -> None:
        import imageio_ffmpeg

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.frame_periods = int(round(1.0 / (FPS * T_s)))
        if self.frame_periods < 1 or abs(self.frame_periods * FPS * T_s - 1.0) > 1e-9:
            raise ValueError(f"T_s = {T_s} s: 1/{FPS} s is not a whole number of control periods")
        self.width, self.height = width, height
        self._writer = imageio_ffmpeg.write_frames(str(self.path), (width, height), fps=FPS,
                                                   codec="libx264", pix_fmt_out="yuv420p",
                                                   macro_block_size=16, quality=6)
        self._writer.send(None)  # start ffmpeg
        self._renderer = None
        self._camera = None
        self._k = 0
        self.frames = 0
        self.render_s = 0.0

    def _setup(self, sim) -> None:
        import mujoco

        try:
            self._renderer = mujoco.Renderer(sim.model, self.height, self.width)
        except Exception as exc:  # noqa: BLE001 - MuJoCo raises several kinds when no GL context exists
            raise RuntimeError(f"offscreen rendering failed ({exc}); set MUJOCO_GL=egl (or osmesa) "
                               f"before MuJoCo is imported (aphi's command line does without DISPLAY)") from exc
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.distance, cam.azimuth, cam.elevation = (CAMERA_DISTANCE_M, CAMERA_AZIMUTH_DEG,
                                                    CAMERA_ELEVATION_DEG)
        self._camera = cam

    def __call__(self, loop, t: float, inp) -> None:  # noqa: ARG002 - the observer signature
        k, self._k = self._k, self._k + 1
        if k % self.frame_periods:
            return
        t0 = time.perf_counter()
        if self._renderer is None:
            self._setup(loop.sim)
        truth = loop.sim.last_output.truth
        frame = self.render(loop.sim, truth.p_world_ee, truth.f_contact_surface,
                            f"t = {t:6.2f} s   phase: {loop.trajectory.phase(t) or '-'}   "
                            f"f_y = {truth.f_contact_surface[1]:6.2f} N")
        self._writer.send(np.ascontiguousarray(frame))
        self.frames += 1
        self.render_s += time.perf_counter() - t0

    def render(self, sim, p_world_ee, f_surface, text: str) -> np.ndarray:
        """One frame (HEIGHT, WIDTH, 3) uint8: the scene, the force arrow, the text."""
        import mujoco

        self._camera.lookat[:] = p_world_ee
        r = self._renderer
        r.update_scene(sim.data, camera=self._camera)
        f = np.asarray(f_surface, dtype=float)  # F_S of the wall has F_W's axes
        scene = r.scene
        if np.linalg.norm(f) > 1e-3 and scene.ngeom < scene.maxgeom:
            g = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                                np.array([0.9, 0.1, 0.1, 1.0], dtype=np.float32))
            start = np.asarray(p_world_ee, dtype=float)
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, 0.015, start, start + FORCE_SCALE_M_PER_N * f)
            scene.ngeom += 1
        return _write_text(r.render(), text)

    def close(self) -> dict:
        self._writer.close()
        if self._renderer is not None:
            self._renderer.close()
        stats = {"file": str(self.path), "frames": self.frames, "fps": FPS,
                 "duration_s": self.frames / FPS, "width": self.width, "height": self.height,
                 "render_ms_per_frame": 1e3 * self.render_s / self.frames if self.frames else None}
        (self.path.parent / VIDEO_JSON).write_text(json.dumps(stats, indent=2) + "\n")
        return stats


def _write_text(image: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(image)
    draw = ImageDraw.Draw(img)
    draw.rectangle((0, 0, img.width, 22), fill=(0, 0, 0))
    draw.text((8, 5), text, fill=(255, 255, 255))
    return np.asarray(img)
