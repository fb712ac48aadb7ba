"""Motion import: BVH, CMU ASF/AMC and DeepMimic motions as one :class:`Motion` record.

Pure numpy. Readers return motions in the file's own length unit with
``Motion.unit_scale`` metres per unit; :func:`joint_positions` gives world
joint positions by forward kinematics; :func:`model_from_motion` and
:func:`pose_from_motion` turn a motion's skeleton and frames into a
:class:`fauna_usd.kinematics.Model` and its poses (metres).
"""
from .motion import (Motion, axis_rotations, end_site_positions, guess_unit_scale,
                     joint_frames, joint_positions)
from .bvh import read_bvh
from .asf import read_asf_amc

__all__ = ["Motion", "axis_rotations", "end_site_positions", "guess_unit_scale",
           "joint_frames", "joint_positions", "read_bvh", "read_asf_amc"]
