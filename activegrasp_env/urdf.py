"""The URDFs the world loads: pybullet's Franka Panda (or its hand alone) with the wrist camera's housing.

The wrist camera is not only a viewpoint: it is a box fixed to ``panda_hand`` (a link named
``wrist_camera``), so every collision check of the arm or the hand (view planning, grasp planning,
motion) and the physics itself include it. The lens sits at the centre of the box's front face, so
the camera never sees its own housing (it lies behind the near plane).

Derived URDFs are written once into the cache directory, keyed by the source file and the housing's
geometry; mesh paths are made absolute so the copies load from anywhere.
"""
from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from hashlib import sha256
from pathlib import Path
from typing import Sequence

from .paths import cache_dir, panda_urdf

CAMERA_LINK = "wrist_camera"
"""Name of the camera-housing link in the derived URDFs."""
_HAND_LINKS = {"panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_grasptarget"}


def _camera_elements(xyz: Sequence[float], size: Sequence[float]) -> tuple[ET.Element, ET.Element]:
    """(link, joint) of a box housing whose front face (+z, the optical axis) is centred on the lens at ``xyz``."""
    sx, sy, sz = (float(s) for s in size)
    centre = f"{float(xyz[0]):.6f} {float(xyz[1]):.6f} {float(xyz[2]) - sz / 2:.6f}"
    link = ET.Element("link", name=CAMERA_LINK)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=centre, rpy="0 0 0")
    ET.SubElement(inertial, "mass", value="0.072")  # a RealSense D435 weighs 72 g
    ET.SubElement(inertial, "inertia", ixx="1e-4", ixy="0", ixz="0", iyy="1e-4", iyz="0", izz="1e-4")
    for tag in ("visual", "collision"):
        el = ET.SubElement(link, tag)
        ET.SubElement(el, "origin", xyz=centre, rpy="0 0 0")
        ET.SubElement(ET.SubElement(el, "geometry"), "box", size=f"{sx:.6f} {sy:.6f} {sz:.6f}")
        if tag == "visual":
            ET.SubElement(ET.SubElement(el, "material", name="camera_grey"), "color", rgba="0.2 0.2 0.22 1")
    joint = ET.Element("joint", name="wrist_camera_joint", type="fixed")
    ET.SubElement(joint, "parent", link="panda_hand")
    ET.SubElement(joint, "child", link=CAMERA_LINK)
    ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
    return link, joint


def _absolute_meshes(robot: ET.Element, src: Path) -> None:
    for mesh in robot.iter("mesh"):
        mesh.set("filename", str(src.parent / mesh.get("filename").replace("package://", "")))


def _write_cached(robot: ET.Element, stem: str, key: str) -> str:
    out = cache_dir() / f"{stem}_{sha256(key.encode()).hexdigest()[:16]}.urdf"
    if out.exists():
        return str(out)
    with tempfile.NamedTemporaryFile("wb", dir=out.parent, suffix=".tmp", delete=False) as f:
        ET.ElementTree(robot).write(f)
    Path(f.name).replace(out)  # atomic: concurrent writers never leave a partial file
    return str(out)


def arm_urdf(camera_xyz: Sequence[float], camera_size: Sequence[float]) -> str:
    """Path of pybullet's ``panda.urdf`` with the camera housing fixed to ``panda_hand``."""
    src = panda_urdf()
    text = src.read_text()
    robot = ET.fromstring(text)
    _absolute_meshes(robot, src)
    link, joint = _camera_elements(camera_xyz, camera_size)
    robot.append(link)
    robot.append(joint)
    return _write_cached(robot, "panda_arm_camera", f"{text}|{list(camera_xyz)}|{list(camera_size)}")


def hand_urdf(camera_xyz: Sequence[float], camera_size: Sequence[float]) -> str:
    """Path of a hand-only URDF cut from pybullet's ``panda.urdf``, with the camera housing."""
    src = panda_urdf()
    text = src.read_text()
    root = ET.fromstring(text)
    robot = ET.Element("robot", name="panda_hand")
    for el in root:
        if el.tag == "link" and el.get("name") in _HAND_LINKS:
            robot.append(el)
        elif el.tag == "joint" and el.find("parent").get("link") in _HAND_LINKS and el.find("child").get("link") in _HAND_LINKS:
            robot.append(el)
    _absolute_meshes(robot, src)
    # Base inertial frame = link frame, so base poses and constraint frames are the hand frame itself.
    robot.find("link[@name='panda_hand']/inertial/origin").set("xyz", "0 0 0")
    link, joint = _camera_elements(camera_xyz, camera_size)
    robot.append(link)
    robot.append(joint)
    return _write_cached(robot, "panda_hand_camera", f"{text}|{list(camera_xyz)}|{list(camera_size)}")
