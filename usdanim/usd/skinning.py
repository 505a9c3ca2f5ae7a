"""Skinned avatar points at any frame, through UsdSkel's own joint transforms (linear blend skinning)."""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel


class SkinnedBody:
    """The first skinned mesh under a SkelRoot, ready to be posed at any time code."""

    def __init__(self, stage: Usd.Stage) -> None:
        self.stage = stage  # the queries below are only valid while the stage lives
        self.cache = UsdSkel.Cache()
        root = next((UsdSkel.Root(p) for p in stage.Traverse() if p.IsA(UsdSkel.Root)), None)
        if root is None:
            raise ValueError("no SkelRoot on the stage")
        self.cache.Populate(root, Usd.TraverseInstanceProxies())
        bindings = self.cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies())
        if not bindings:
            raise ValueError("no skinned mesh under the SkelRoot")
        binding = bindings[0]
        self.skel_query = self.cache.GetSkelQuery(binding.GetSkeleton())
        self.skinning = binding.GetSkinningTargets()[0]
        prim = self.skinning.GetPrim()
        mesh = UsdGeom.Mesh(prim)
        self.points = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
        self.faces = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
        indices, weights = self.skinning.ComputeJointInfluences()
        k = self.skinning.GetNumInfluencesPerComponent()
        self.indices = np.asarray(indices, dtype=np.int64).reshape(-1, k)
        self.weights = np.asarray(weights, dtype=np.float64).reshape(-1, k)
        self.geom_bind = np.array(self.skinning.GetGeomBindTransform(), dtype=np.float64)
        # skinning happens in the skeleton's space; a referenced character's sits under transforms of its own
        skel_prim = binding.GetSkeleton().GetPrim()
        self.skel_to_world = np.array(UsdGeom.Xformable(skel_prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default()))

    def joint_world(self, frame: float) -> np.ndarray:
        """(J, 4, 4) joint-to-world matrices (row-vector convention, as Gf) at ``frame``."""
        xforms = self.skel_query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(float(frame))))
        return np.array([np.array(m) for m in xforms])

    def points_at(self, frame: float) -> np.ndarray:
        """(V, 3) skinned points at ``frame``."""
        skin = self.skel_query.ComputeSkinningTransforms(Usd.TimeCode(float(frame)))
        m = np.array([np.array(x) for x in skin])  # (J, 4, 4) row-vector
        p = np.hstack([self.points, np.ones((len(self.points), 1))]) @ self.geom_bind
        out = np.zeros((len(p), 4))
        for c in range(self.indices.shape[1]):
            out += self.weights[:, c : c + 1] * np.einsum("vi,vij->vj", p, m[self.indices[:, c]])
        return (out @ self.skel_to_world)[:, :3]
