"""The knowledge database (Cheng & Moura §III) and walkcap's USD schema.

Pure numerical modules (no pxr, no mitsuba): `body` (12-part model and its dimensions),
`geometry` (part meshes), `kinematics` (3-D and 14-DOF forward kinematics), `gait` (the gait
prior and the stochastic model), `motion` (joint-local animation), `mocap` (motion-capture
readers and BVH retargeting). `schemas.usd` registers the USD API schemas and is the only
module here that imports pxr.
"""
