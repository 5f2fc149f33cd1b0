"""Load the WelCH scenes and look up the indices the simulator loop needs, by name.

All index helpers return arrays in the project's (leg, joint) order: leg j = 1..6 in
row j-1, joint k = 1..4 in column k-1 (names ``leg{j}_q{k}``).
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from controllers.geometry import N_JOINTS_PER_LEG, N_LEGS, joint_name
from controllers.params import WelchParams
from welch_sim.exceptions import ModelBuildError
from welch_sim.inclination import (
    corner_distance,
    corner_start,
    gravity_in_support_frame,
    ledge_distance,
    scene_inclination,
)
from welch_sim.model import generated
from welch_sim.model.generate import MODEL_DIR, build_model_files, write_model_files
from welch_sim.model.mjcf import SCENE_FILES
from welch_sim.model.params import ModelParams

#: Name of the home keyframe in every scene.
HOME_KEY = "home"


def scene_path(name: str) -> Path:
    """Path of the scene file ``name`` is built from: ``"floor"`` or ``"wall"``, and the
    floor's for the generated ``"ceiling"``, ``"incline:DEG"``, ``"corner"`` and
    ``"corner:DIST"`` (:mod:`welch_sim.inclination`, :mod:`welch_sim.model.generated`)."""
    try:
        deg = scene_inclination(name)
    except ValueError as exc:
        raise ModelBuildError(f"{MODEL_DIR}: scene: {exc}") from None
    generated_scene = deg is not None or corner_distance(name) is not None
    generated_scene = generated_scene or ledge_distance(name) is not None
    return MODEL_DIR / SCENE_FILES["floor" if generated_scene else name]


def _edit(name: str):
    """The MjSpec edit that generates scene ``name`` from its file, or None (shipped)."""
    deg, dist = scene_inclination(name), corner_distance(name)
    ledge = ledge_distance(name)
    if deg is None and dist is None and ledge is None:
        return None

    def edit(spec: mujoco.MjSpec) -> None:
        base_home = np.array(list(spec.keys[0].qpos)[:3], dtype=float)
        if dist is not None:
            generated.add_corner_wall(spec, dist, corner_start(name))
            generated.add_edge_camera(spec, base_home)
        elif ledge is not None:
            generated.add_ledge(spec, ledge)
            generated.add_edge_camera(spec, base_home)
        else:
            generated.add_upright_camera(spec, deg, base_home)

    return edit


def _compile(path: Path, edit) -> mujoco.MjModel:
    if edit is None:
        return mujoco.MjModel.from_xml_path(str(path))
    spec = mujoco.MjSpec.from_file(str(path))
    edit(spec)
    return spec.compile()


def load_scene(name: str, params: WelchParams | ModelParams | None = None) -> mujoco.MjModel:
    """Compile a scene.

    Args:
        name: ``"floor"``, ``"wall"``, ``"ceiling"``, ``"incline:DEG"`` (DEG in
            [0, 180]), ``"corner"`` or ``"corner:DIST"`` (DIST in [0.5, 100] m), and
            ``"corner_wall"``, ``"corner_wall:DIST"`` (the corner, the robot's start on
            the wall).
            ``ceiling`` and ``incline:DEG`` are the floor scene with gravity turned by
            DEG about the support's x axis
            (:func:`welch_sim.inclination.gravity_in_support_frame`) and a camera
            ``video`` whose image down is gravity's; the corner is the floor scene with a
            glass wall DIST ahead (:mod:`welch_sim.model.generated`).
        params: If given, the model files are generated from these parameters (as
            :func:`build_model_files` takes them) into a temporary folder and compiled
            from there; otherwise the committed files in ``models/welch`` are used.

    Returns:
        The compiled model (keyframe ``home`` holds the scene's home pose and controls).
    """
    path = scene_path(name)
    edit = _edit(name)
    if params is None:
        model = _compile(path, edit)
    else:
        with tempfile.TemporaryDirectory(prefix="welch_model_") as tmp:
            write_model_files(build_model_files(params, tmp))
            model = _compile(Path(tmp) / path.name, edit)
    deg = scene_inclination(name)
    if deg is not None:
        # The floor's support frame is the world frame, so gravity in the support frame
        # is gravity in the world.
        g = float(np.linalg.norm(model.opt.gravity))
        model.opt.gravity[:] = gravity_in_support_frame(deg, g)
    return model


def _ids(model: mujoco.MjModel, objtype: mujoco.mjtObj, names: list[str]) -> np.ndarray:
    ids = np.array([mujoco.mj_name2id(model, objtype, n) for n in names], dtype=int)
    missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise ModelBuildError(f"model: '{missing[0]}' is missing (not a WelCH model?)")
    return ids


def _joint_names() -> list[str]:
    return [joint_name(j, k) for j in range(1, N_LEGS + 1) for k in range(1, 5)]


def joint_ids(model: mujoco.MjModel) -> np.ndarray:
    """Joint ids of ``leg{j}_q{k}``, shape (6, 4)."""
    ids = _ids(model, mujoco.mjtObj.mjOBJ_JOINT, _joint_names())
    return ids.reshape(N_LEGS, N_JOINTS_PER_LEG)


def joint_qpos_adr(model: mujoco.MjModel) -> np.ndarray:
    """Addresses in ``data.qpos`` of the 24 hinge joints, shape (6, 4)."""
    return model.jnt_qposadr[joint_ids(model)]


def joint_dof_adr(model: mujoco.MjModel) -> np.ndarray:
    """Addresses in ``data.qvel`` of the 24 hinge joints, shape (6, 4)."""
    return model.jnt_dofadr[joint_ids(model)]


def position_actuator_ids(model: mujoco.MjModel) -> np.ndarray:
    """Ids (= indices into ``data.ctrl``) of the position servos ``leg{j}_q{k}``, (6, 4)."""
    ids = _ids(model, mujoco.mjtObj.mjOBJ_ACTUATOR, _joint_names())
    return ids.reshape(N_LEGS, N_JOINTS_PER_LEG)


def suction_actuator_ids(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the adhesion actuators ``leg{j}_suction`` (ctrl 0..1), shape (6,)."""
    names = [f"leg{j}_suction" for j in range(1, N_LEGS + 1)]
    return _ids(model, mujoco.mjtObj.mjOBJ_ACTUATOR, names)


def foot_site_ids(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the sites ``leg{j}_foot`` (centre of each cup's contact face), shape (6,)."""
    names = [f"leg{j}_foot" for j in range(1, N_LEGS + 1)]
    return _ids(model, mujoco.mjtObj.mjOBJ_SITE, names)


def cup_body_ids(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the bodies ``leg{j}_cup``, shape (6,)."""
    names = [f"leg{j}_cup" for j in range(1, N_LEGS + 1)]
    return _ids(model, mujoco.mjtObj.mjOBJ_BODY, names)


def base_body_id(model: mujoco.MjModel) -> int:
    """Id of the free-floating body ``base``."""
    return int(_ids(model, mujoco.mjtObj.mjOBJ_BODY, ["base"])[0])


def root_qpos_adr(model: mujoco.MjModel) -> int:
    """Address in ``data.qpos`` of the free joint ``root`` (position then quaternion w x y z)."""
    jid = int(_ids(model, mujoco.mjtObj.mjOBJ_JOINT, ["root"])[0])
    return int(model.jnt_qposadr[jid])


def support_frame(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """World position (3,) and rotation matrix (3, 3) of the scene's ``support`` site.

    The site's xy plane is the support surface, its z axis the outward normal (on the wall
    y points up). The robot's base at plane pose (x, y, theta) sits at
    ``pos + R @ (x, y, H)`` with ``H = L3 + L4`` and its body axes ``R @ Rz(theta)``.
    """
    sid = int(_ids(model, mujoco.mjtObj.mjOBJ_SITE, ["support"])[0])
    pos = np.array(model.site_pos[sid], dtype=float)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(model.site_quat[sid], dtype=float))
    # The support site is a child of the world body, so its local frame is its world frame.
    return pos, rot.reshape(3, 3)


@dataclasses.dataclass(frozen=True, eq=False)
class SupportPlane:
    """A plane of the scene the cups can hold: its support frame in the world.

    ``rotation``'s columns are the frame's x, y and z axes; xy is the surface, z its
    outward normal (into the free space). Plane coordinates (x, y, height) of a point
    ``p`` are ``rotation.T @ (p - origin)``.
    """

    name: str  # the plane geom's name: "floor" or "wall"
    site: str  # the support site: "support" (where the robot starts) or "support_<name>"
    origin: np.ndarray  # (3,) [m] world
    rotation: np.ndarray  # (3, 3) world <- plane

    @property
    def normal(self) -> np.ndarray:
        """Outward unit normal (3,) in the world."""
        return self.rotation[:, 2].copy()

    def to_world(self, xy, height: float = 0.0) -> np.ndarray:
        """World points (..., 3) of plane points ``xy`` (..., 2) at ``height`` [m] above it."""
        p = np.asarray(xy, dtype=float)
        local = np.concatenate([p[..., :2], np.full(p.shape[:-1] + (1,), float(height))], -1)
        return self.origin + local @ self.rotation.T

    def to_plane(self, points) -> np.ndarray:
        """Plane coordinates (..., 3) = (x, y, height) of world points (..., 3)."""
        return (np.asarray(points, dtype=float) - self.origin) @ self.rotation


def support_planes(model: mujoco.MjModel) -> dict[str, SupportPlane]:
    """The scene's support planes by name, the start plane (site ``support``) first.

    Every support site (``support``, ``support_<name>``) lies on a plane geom of the world
    body with the same outward normal; the plane is named after that geom (``floor``,
    ``wall``; the generated ``ceiling`` and ``incline:DEG`` have the floor's geom), or on
    a face of a box geom of the world body with that face's outward normal (the ledge's
    top and face). The corner and the ledge have ``floor`` (start) and ``wall``; the
    others one plane.

    Raises:
        ModelBuildError: a support site lies on no such plane geom.
    """
    planes: dict[str, SupportPlane] = {}
    sites = [i for i in range(model.nsite) if model.site(i).name.startswith("support")]
    sites.sort(key=lambda i: model.site(i).name != "support")
    kinds = (int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_BOX))
    geoms = [
        g
        for g in range(model.ngeom)
        if int(model.geom_type[g]) in kinds
        and model.geom_bodyid[g] == 0
        and (model.geom_contype[g] or model.geom_conaffinity[g])  # not a visual box
    ]
    for sid in sites:
        site = model.site(sid).name
        pos = np.array(model.site_pos[sid], dtype=float)
        rot = _quat_mat(model.site_quat[sid])
        for g in geoms:
            if _on_face(model, g, pos, rot[:, 2]):
                name = model.geom(g).name
                planes[name] = SupportPlane(name, site, pos, rot)
                break
        else:
            raise ModelBuildError(f"model: support site '{site}' lies on no plane geom")
    return planes


def _on_face(model: mujoco.MjModel, g: int, pos, normal) -> bool:
    """Whether the point ``pos`` lies on the plane of geom ``g``'s face with the outward
    ``normal`` (a plane geom: its own plane; a box (the ledge): inside one of its six
    faces, not on its rim)."""
    grot = _quat_mat(model.geom_quat[g])
    rel = (pos - model.geom_pos[g]) @ grot
    if int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_PLANE):
        return abs(rel[2]) < 1e-9 and grot[:, 2] @ normal > 1.0 - 1e-9
    size = model.geom_size[g]
    for k in range(3):
        others = [i for i in range(3) if i != k]
        inside = all(abs(rel[i]) < size[i] - 1e-9 for i in others)  # not on the face's rim
        for sign in (1.0, -1.0):
            face = abs(rel[k] - sign * size[k]) < 1e-9
            if face and inside and sign * grot[:, k] @ normal > 1.0 - 1e-9:
                return True
    return False


def _quat_mat(quat) -> np.ndarray:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat, dtype=float))
    return rot.reshape(3, 3)


def video_camera_id(model: mujoco.MjModel) -> int | None:
    """Id of the scene's camera ``video`` (generated scenes), or None (free camera)."""
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, generated.VIDEO_CAMERA)
    return int(cid) if cid >= 0 else None


def nominal_height(model: mujoco.MjModel) -> float:
    """Hip-plane height above the support with all joints 0, L3 + L4 [m], from the model."""
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    data.qpos[joint_qpos_adr(model)] = 0.0
    mujoco.mj_kinematics(model, data)
    base = base_body_id(model)
    normal = data.xmat[base].reshape(3, 3)[:, 2]
    feet = data.site_xpos[foot_site_ids(model)]
    return float(np.mean((data.xpos[base] - feet) @ normal))


def base_qpos_from_plane_pose(
    model: mujoco.MjModel, x: float, y: float, theta: float, height: float | None = None
) -> np.ndarray:
    """Free-joint qpos (position, quaternion w x y z), shape (7,), of the base at plane pose
    (x [m], y [m], theta [rad]) in the scene's support frame, ``height`` [m] above it
    (default :func:`nominal_height`)."""
    pos, rot = support_frame(model)
    h = nominal_height(model) if height is None else height
    c, s = np.cos(theta), np.sin(theta)
    body_rot = rot @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, body_rot.ravel())
    return np.concatenate([pos + rot @ np.array([x, y, h]), quat])


def home_key_id(model: mujoco.MjModel) -> int:
    """Id of the keyframe ``home``."""
    return int(_ids(model, mujoco.mjtObj.mjOBJ_KEY, [HOME_KEY])[0])


def reset_to_home(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Reset ``data`` to the ``home`` keyframe (pose and controls) and run ``mj_forward``."""
    mujoco.mj_resetDataKeyframe(model, data, home_key_id(model))
    mujoco.mj_forward(model, data)
