"""Motion-capture readers and gait analysis for the knowledge database (Cheng & Moura §III).

- `asf_amc`: Acclaim ASF skeletons, AMC motions and the CMU subject-35 channel matrix.
- `bvh`: Biovision Hierarchy files and their forward kinematics.
- `sagittal`: clinical sagittal joint angles from world joint positions.
- `gait_events`: heel-strike detection (Zeni et al. 2008), cycle cutting, time normalisation.
- `retarget`: BVH → `schemas.motion.Motion` on the 12-part walker.

All pure numpy/scipy; `schemas/build_gait_prior.py` ties them together into the gait prior.
"""
