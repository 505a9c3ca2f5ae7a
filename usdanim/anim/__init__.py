"""The avatar: skeleton and skinned body, motion clips, and their composition along 3D paths."""
