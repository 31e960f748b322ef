"""RGB-D and instance rendering by Open3D ray casting (Embree, on the CPU).

Camera frame: x right, y down, z forward (CAD's). Pixel (u, v) has its centre at (u + 0.5, v + 0.5)
in the continuous image coordinates the intrinsics use. Rays are cast with camera-frame directions
K^-1 [u, v, 1] (z component 1), so the hit distance Open3D returns is the z-depth, not the range.

A frame is one geometry: every triangle's colour and instance id (0 = not an object) are looked up
by the primitive id a ray hits. Rendering a whole image is optional (``render_full``): the
observation needs only a coarse instance map and each detection's crop (``SparseView``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coid.sim.meshes import Mesh

SKY = np.array([0.62, 0.72, 0.85], np.float32)
SUN = np.array([0.45, -0.35, 0.82])
SUN = SUN / np.linalg.norm(SUN)


@dataclass
class Camera:
    """A pinhole camera: image size and horizontal field of view, square pixels."""

    width: int = 1920
    height: int = 1080
    hfov_deg: float = 120.0

    @property
    def intrinsics(self) -> np.ndarray:
        f = self.width / 2 / np.tan(np.radians(self.hfov_deg) / 2)
        return np.array([[f, 0, self.width / 2], [0, f, self.height / 2], [0, 0, 1]])


def camera_pose(x: float, y: float, yaw: float, height: float) -> np.ndarray:
    """Camera-to-world [4, 4] of a level camera at (x, y, height) looking along yaw (world frame
    x east, y north, z up; yaw counter-clockwise from +x): columns are right, down, forward."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.array([[s, 0, c], [-c, 0, s], [0, -1, 0]])
    T[:3, 3] = (x, y, height)
    return T


class Frame:
    """The triangles of one moment seen from one camera, ready to cast rays at."""

    def __init__(self, mesh: Mesh, instance: np.ndarray, threads: int = 0):
        import open3d as o3d

        self.colour = mesh.c
        self.instance = instance.astype(np.int64)  # [F] per triangle
        self.scene = o3d.t.geometry.RaycastingScene(nthreads=threads)
        tm = o3d.t.geometry.TriangleMesh()
        tm.vertex.positions = o3d.core.Tensor(mesh.v)
        tm.triangle.indices = o3d.core.Tensor(mesh.f)
        self.scene.add_triangles(tm)
        self.rays_cast = 0
        self._instance = np.append(self.instance, 0)
        self._colour = np.concatenate([self.colour, SKY[None]]).astype(np.float32)
        self._grey = None  # per-triangle luma, made on the first grey cast

    def grey_of(self, luma: np.ndarray) -> np.ndarray:
        """Per-triangle grey level (sky last) for the luma weights ``luma`` [3]."""
        if self._grey is None:
            c = self._colour
            self._grey = (c[:, 0] * luma[0] + c[:, 1] * luma[1] + c[:, 2] * luma[2]).astype(
                np.float32)
        return self._grey

    def cast(self, pose: np.ndarray, K: np.ndarray, uv: np.ndarray, shade: bool = True,
             luma: np.ndarray | None = None) -> dict:
        """Cast rays through continuous pixel coordinates uv [k, 2]; returns z-depth [k] (inf on a
        miss), instance [k] and, with ``shade``, the shaded colour [k, 3] in [0, 1] or, with
        ``luma`` weights [3] too, only its grey level [k] (the same Lambert-and-fog shading on
        one channel instead of three: what the HOG crops need)."""
        import open3d as o3d

        R = pose[:3, :3].astype(np.float32)
        x = ((uv[:, 0] - K[0, 2]) / K[0, 0]).astype(np.float32)[:, None]
        y = ((uv[:, 1] - K[1, 2]) / K[1, 1]).astype(np.float32)[:, None]
        rays = np.empty((len(uv), 6), np.float32)
        rays[:, :3] = pose[:3, 3]
        rays[:, 3:] = x * R[:, 0] + y * R[:, 1] + R[:, 2]
        hit = self.scene.cast_rays(o3d.core.Tensor(rays))
        self.rays_cast += len(uv)
        t = hit["t_hit"].numpy()
        # a miss has primitive id 2^32 - 1: clip it onto the sentinel row (instance 0, sky)
        prim = np.minimum(hit["primitive_ids"].numpy(), len(self.instance)).astype(np.int64)
        out = {"depth": t, "instance": self._instance[prim]}
        if shade:
            n = hit["primitive_normals"].numpy()
            # Lambert with ambient; |n.l| as the fan-triangulated caps are not all wound outward
            lam = 0.45 + 0.55 * np.abs(n[:, 0] * SUN[0] + n[:, 1] * SUN[1] + n[:, 2] * SUN[2])
            # fog: distant surfaces fade towards the sky, as they do in CARLA's renders
            fog = np.clip((np.nan_to_num(t, posinf=1e4) - 60.0) / 300.0, 0, 0.5)
            if luma is not None:  # linear in the colour: grey of the shaded colour, one channel
                g = self.grey_of(luma)
                sky = g[-1]
                out["grey"] = np.where(np.isfinite(t), g[prim] * lam * (1 - fog) + sky * fog,
                                       sky).astype(np.float32)
                return out
            fog = fog[:, None]
            col = self._colour[prim] * lam[:, None]
            col = np.where(np.isfinite(t)[:, None], col * (1 - fog) + SKY * fog, SKY)
            out["colour"] = col.astype(np.float32)
        return out


def rotate(x: np.ndarray, R: np.ndarray) -> np.ndarray:
    """x @ R.T for tall x [k, 3], by broadcasting: BLAS threads fight over busy cores (a 130k-row
    product took 80 ms, not 4, with three jobs on two cores)."""
    return x[:, 0:1] * R[:, 0] + x[:, 1:2] * R[:, 1] + x[:, 2:3] * R[:, 2]


def pixel_grid(x0: float, y0: float, x1: float, y1: float, nx: int, ny: int) -> np.ndarray:
    """Centres of an nx-by-ny grid of cells tiling the box [x0, x1] x [y0, y1], row-major,
    [ny * nx, 2]."""
    xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
    out = np.empty((ny, nx, 2))
    out[:, :, 0] = xs[None, :]
    out[:, :, 1] = ys[:, None]
    return out.reshape(-1, 2)


def render_full(frame: Frame, pose: np.ndarray, cam: Camera, rng=None,
                noise: float = 0.01) -> dict:
    """Every pixel: rgb [H, W, 3] uint8, depth [H, W] float32 (z-depth, inf = sky), instance
    [H, W] int64."""
    W, H = cam.width, cam.height
    out = frame.cast(pose, cam.intrinsics, pixel_grid(0, 0, W, H, W, H))
    rgb = out["colour"].reshape(H, W, 3)
    if rng is not None and noise:
        rgb = rgb + rng.normal(0, noise, rgb.shape).astype(np.float32)
    return {"rgb": (np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8),
            "depth": out["depth"].reshape(H, W), "instance": out["instance"].reshape(H, W)}
