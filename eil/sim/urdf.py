"""The Panda URDF as PyBullet loads it: the same file Pinocchio reads, with ``package://``
mesh paths made absolute, and (fast render path) collision geometry copied in as visuals."""

from __future__ import annotations

import copy
import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from eil.robots.kinematics import panda_urdf, robots_share_dir


def bullet_urdf(fast_visuals: bool = True) -> Path:
    """A cached rewrite of example-robot-data's Panda URDF for PyBullet.

    ``fast_visuals`` replaces each link's visual meshes (.dae, ~30 ms a frame in TinyRenderer)
    by its collision geometry (.stl and boxes, ~1 ms a frame). Joints and origins are untouched,
    so the kinematics stay identical to Pinocchio's model.
    """
    source = panda_urdf()
    share = robots_share_dir()
    text = source.read_text()
    key = hashlib.sha1(f"{source}|{fast_visuals}|{text}".encode()).hexdigest()[:12]
    out = Path(tempfile.gettempdir()) / f"eil-panda-{key}.urdf"
    if out.is_file():
        return out
    root = ET.fromstring(text)
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://"):
            mesh.set("filename", str(share / name[len("package://") :]))
    if fast_visuals:
        for link in root.iter("link"):
            for visual in link.findall("visual"):
                link.remove(visual)
            for collision in link.findall("collision"):
                visual = ET.SubElement(link, "visual")
                for child in collision:
                    visual.append(copy.deepcopy(child))
    tmp = out.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(ET.tostring(root, encoding="unicode"))
    os.replace(tmp, out)  # atomic: concurrent workers never read a half-written file
    return out
