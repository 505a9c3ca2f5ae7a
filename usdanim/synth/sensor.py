"""Depth sensor model: what a structured-light / ToF RGB-D camera makes of the true depth.

Noise after Nguyen et al. 2012 (Kinect): axial sigma = 1.2 mm + 1.9 mm · (z − 0.4 m)², millimetre quantisation,
no return beyond ``max_range`` or nearer than ``min_range``, holes at grazing incidence, dropouts at depth edges,
sparse speckle holes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DepthSensor:
    """Parameters of the depth model (metres)."""

    min_range: float = 0.35
    max_range: float = 5.0
    sigma_base: float = 0.0012
    sigma_quad: float = 0.0019
    grazing_cos: float = 0.17
    edge_jump: float = 0.06
    edge_dropout: float = 0.6
    speckle: float = 0.004

    def sigma(self, z: np.ndarray) -> np.ndarray:
        """Axial standard deviation (metres) at true depth z (metres)."""
        return self.sigma_base + self.sigma_quad * (z - 0.4) ** 2

    def measure(self, depth: np.ndarray, cos_incidence: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(h, w) uint16 millimetres from true depth (h, w) float metres; 0 = no return."""
        z = np.where(np.isfinite(depth), depth, 0.0).astype(np.float64)
        noisy = z + rng.normal(0.0, 1.0, z.shape) * self.sigma(z)
        valid = (z > self.min_range) & (z < self.max_range)
        # Grazing angles: certain loss below grazing_cos, falling chance of loss up to twice that.
        graze = np.clip((cos_incidence - self.grazing_cos) / self.grazing_cos, 0.0, 1.0)
        valid &= rng.random(z.shape) < graze
        # Depth edges: a jump to a neighbour drops the pixel with some probability.
        jump = np.zeros(z.shape, dtype=bool)
        dz_u = np.abs(np.diff(z, axis=1)) > self.edge_jump
        dz_v = np.abs(np.diff(z, axis=0)) > self.edge_jump
        jump[:, 1:] |= dz_u
        jump[:, :-1] |= dz_u
        jump[1:, :] |= dz_v
        jump[:-1, :] |= dz_v
        valid &= ~(jump & (rng.random(z.shape) < self.edge_dropout))
        valid &= rng.random(z.shape) >= self.speckle
        mm = np.round(noisy * 1000.0)
        mm = np.where(valid, np.clip(mm, 1, 65534), 0)
        return mm.astype(np.uint16)
