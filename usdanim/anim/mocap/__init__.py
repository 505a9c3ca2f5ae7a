"""Captured motion: BVH and UsdSkel clips read, retargeted onto the avatar's skeleton (or a user's character),
analysed once (foot contacts, loop, stride, in-air states) and kept in a clip library the composition draws on."""
