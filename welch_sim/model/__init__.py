"""WelCH model files: builder (MJCF, URDF, meshes, README) and helpers to load and index them.

Public API:

* :func:`load_model_params` ``(path=None) -> ModelParams`` and :func:`model_params`
  ``(params=None) -> ModelParams``: the parameter source's tables for the model (masses,
  servos, cups, MuJoCo's contact and solver settings) validated, with the controllers'
  geometry and joints;
* :func:`build_model_files` ``(params=None, out_dir=None) -> dict[Path, str]`` and
  :func:`write_model_files` ``(files) -> None`` (CLI: ``python -m welch_sim.model.build``);
* :func:`scene_path` ``(name) -> Path`` and :func:`load_scene` ``(name, params=None) ->
  mujoco.MjModel`` for ``name`` in ``"floor"``, ``"wall"``, ``"ceiling"``,
  ``"incline:DEG"``, ``"corner"``, ``"corner:DIST"``, ``"corner_wall"``, ``"corner_wall:DIST"``;
* :func:`support_planes` ``(model) -> dict[str, SupportPlane]``: each plane the cups can
  hold (the corner's floor and wall), its frame (origin, axes, normal) in the world;
  :func:`video_camera_id` ``(model) -> int | None``: the generated scenes' camera ``video``;
* index helpers in (leg, joint) order: :func:`joint_qpos_adr`, :func:`joint_dof_adr`,
  :func:`position_actuator_ids` (6, 4); :func:`suction_actuator_ids`,
  :func:`foot_site_ids`, :func:`cup_body_ids` (6,); :func:`base_body_id`,
  :func:`root_qpos_adr`, :func:`support_frame`, :func:`home_key_id`, :func:`reset_to_home`;
* poses: :func:`nominal_height` ``(model) -> float`` (L3 + L4) and
  :func:`base_qpos_from_plane_pose` ``(model, x, y, theta, height=None) -> (7,)``.
"""

from welch_sim.model.generate import MODEL_DIR, build_model_files, write_model_files
from welch_sim.model.params import ModelParams, load_model_params, model_params
from welch_sim.model.scene import (
    HOME_KEY,
    SupportPlane,
    base_body_id,
    base_qpos_from_plane_pose,
    cup_body_ids,
    foot_site_ids,
    home_key_id,
    joint_dof_adr,
    joint_ids,
    joint_qpos_adr,
    load_scene,
    nominal_height,
    position_actuator_ids,
    reset_to_home,
    root_qpos_adr,
    scene_path,
    suction_actuator_ids,
    support_frame,
    support_planes,
    video_camera_id,
)

__all__ = [
    "HOME_KEY",
    "MODEL_DIR",
    "ModelParams",
    "SupportPlane",
    "base_body_id",
    "base_qpos_from_plane_pose",
    "build_model_files",
    "cup_body_ids",
    "foot_site_ids",
    "home_key_id",
    "joint_dof_adr",
    "joint_ids",
    "joint_qpos_adr",
    "load_model_params",
    "load_scene",
    "model_params",
    "nominal_height",
    "position_actuator_ids",
    "reset_to_home",
    "root_qpos_adr",
    "scene_path",
    "suction_actuator_ids",
    "support_frame",
    "support_planes",
    "video_camera_id",
    "write_model_files",
]
