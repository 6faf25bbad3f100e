"""``annotations/NNNN.xml`` of a GraspNet frame (reference A.4), in graspnetAPI's layout.

::

    <scene>
      <obj>
        <obj_id>3</obj_id>                       0-based object id
        <obj_name>003</obj_name>
        <obj_path>models/003/nontextured.ply</obj_path>
        <pos_in_world>x y z</pos_in_world>       metres, object origin in this camera's frame
        <ori_in_world>w x y z</ori_in_world>     unit quaternion, scalar first (transforms3d order)
      </obj>
      ...
    </scene>

Despite the element names, the pose is object → *this* camera: graspnetAPI's ``loadGrasp`` multiplies it
by ``camera_pose`` and then by its inverse. graspnetAPI reads the children by position, so the child
order above is part of the format. Its writer rounds to 4 decimals; this one writes ``XML_DECIMALS``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from edgegrasp.errors import DatasetError, InputError
from edgegrasp.utils.atomic import write_bytes_atomic

XML_DECIMALS = 8
"""Decimals written for positions (m) and quaternions; graspnetAPI writes 4 (≤ 0.05 mm, ~0.01° rounding)."""
OBJ_FIELDS = ("obj_id", "obj_name", "obj_path", "pos_in_world", "ori_in_world")
"""Children of each ``<obj>``, in graspnetAPI's order."""
XML_INDENT = "    "
"""graspnetAPI's pretty-print indentation."""


@dataclass(frozen=True)
class ObjectAnnotation:
    """One ``<obj>``: id, name, model path and (4, 4) float64 object → camera pose (metres)."""

    obj_id: int
    name: str
    path: str
    pose: np.ndarray


def matrix_to_quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation → (4,) unit quaternion ``[w, x, y, z]`` with w ≥ 0."""
    xyzw = Rotation.from_matrix(np.asarray(rotation, dtype=np.float64)).as_quat()
    wxyz = np.roll(xyzw, 1)
    return wxyz if wxyz[0] >= 0 else -wxyz


def quat_wxyz_to_matrix(quat: np.ndarray) -> np.ndarray:
    """(4,) quaternion ``[w, x, y, z]`` (normalised here) → (3, 3) float64 rotation."""
    q = np.asarray(quat, dtype=np.float64)
    if q.shape != (4,) or not np.isfinite(q).all() or np.linalg.norm(q) == 0:
        raise InputError(f"quaternion must be 4 finite numbers [w, x, y, z], not all zero; got {q.tolist()}")
    return Rotation.from_quat(np.roll(q, -1)).as_matrix()


def default_object_name(obj_id: int) -> str:
    return f"{int(obj_id):03d}"


def default_object_path(obj_id: int) -> str:
    return f"models/{int(obj_id):03d}/nontextured.ply"


def write_annotations(path: str | Path, objects: list[ObjectAnnotation]) -> Path:
    """Write ``annotations/NNNN.xml`` atomically, objects in list order (keep object_id_list order)."""
    top = ET.Element("scene")
    fmt = f"{{:.{XML_DECIMALS}f}}"
    for obj in objects:
        pose = np.asarray(obj.pose, dtype=np.float64)
        entry = ET.SubElement(top, "obj")
        values = (
            str(int(obj.obj_id)),
            obj.name,
            obj.path,
            " ".join(fmt.format(v) for v in pose[:3, 3]),
            " ".join(fmt.format(v) for v in matrix_to_quat_wxyz(pose[:3, :3])),
        )
        for tag, text in zip(OBJ_FIELDS, values):
            ET.SubElement(entry, tag).text = text
    ET.indent(top, space=XML_INDENT)
    data = ET.tostring(top, encoding="utf-8", xml_declaration=True) + b"\n"
    return write_bytes_atomic(path, data)


def read_annotations(path: str | Path) -> list[ObjectAnnotation]:
    """Parse ``annotations/NNNN.xml``; raises ``DatasetError`` naming the file and the bad element."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"annotation file not found: {path}")
    try:
        top = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise DatasetError(f"{path}: not valid XML ({exc})") from exc
    out = []
    for i, entry in enumerate(top.findall("obj")):
        texts = {}
        for tag in OBJ_FIELDS:
            child = entry.find(tag)
            if child is None or child.text is None:
                raise DatasetError(f"{path}: <obj> #{i} has no <{tag}>")
            texts[tag] = child.text.strip()
        try:
            obj_id = int(texts["obj_id"])
            pos = np.array([float(v) for v in texts["pos_in_world"].split()])
            quat = np.array([float(v) for v in texts["ori_in_world"].split()])
        except ValueError as exc:
            raise DatasetError(f"{path}: <obj> #{i} has a non-numeric field ({exc})") from exc
        if pos.shape != (3,) or quat.shape != (4,):
            raise DatasetError(
                f"{path}: <obj> #{i}: <pos_in_world> needs 3 numbers and <ori_in_world> 4 (w x y z), "
                f"got {pos.size} and {quat.size}"
            )
        pose = np.eye(4)
        try:
            pose[:3, :3] = quat_wxyz_to_matrix(quat)
        except InputError as exc:
            raise DatasetError(f"{path}: <obj> #{i} <ori_in_world>: {exc}") from exc
        pose[:3, 3] = pos
        out.append(ObjectAnnotation(obj_id, texts["obj_name"], texts["obj_path"], pose))
    return out
