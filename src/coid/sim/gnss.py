"""GNSS pose noise after the SBG Ellipse2-D spec the paper uses: N(0, 1.2 m) on each map axis
(x and y; the CAD data shows no altitude noise) and N(0, 0.2 deg) on yaw."""

from __future__ import annotations

import numpy as np

from coid.data.v2x_frames import yaw_noise_pose

SIGMA_XY = 1.2
SIGMA_YAW_DEG = 0.2


def noisy_pose(clean: np.ndarray, rng: np.random.Generator, sigma_xy: float = SIGMA_XY,
               sigma_yaw_deg: float = SIGMA_YAW_DEG) -> np.ndarray:
    """The measured camera-to-world pose: the clean one turned about the vertical through the
    camera by a yaw error and shifted on the map plane (the importers' model too)."""
    return yaw_noise_pose(clean, rng, sigma_xy, sigma_yaw_deg)


def resample(obs, rng: np.random.Generator, sigma_xy: float = SIGMA_XY,
             sigma_yaw_deg: float = SIGMA_YAW_DEG):
    """A copy of a simulated observation with fresh GNSS noise of the given spread (a noise sweep,
    or augmentation); needs its clean pose."""
    from dataclasses import replace

    if obs.clean_pose is None:
        raise ValueError("re-sampling GNSS noise needs the clean pose (simulated data)")
    pose = noisy_pose(obs.clean_pose, rng, sigma_xy, sigma_yaw_deg)
    world = (obs.pos.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]).astype(np.float32)
    return replace(obs, gnss_pose=pose, pos_world=world)
