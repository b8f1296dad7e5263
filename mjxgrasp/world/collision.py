"""How scene geoms collide in simulation: cylinders as inscribed prism hulls.

Every colliding cylinder geom collides as a :data:`PRISM_SIDES`-sided prism hull (mesh)
inscribed in it, in both trial engines (MJX has no box-cylinder or mesh-cylinder
collisions) and when a scene settles (:meth:`mjxgrasp.Scene.settled`), so that a settled
scene is at rest in the trial model: a lying cylinder settled as a true cylinder would rest
on a prism edge and roll up to pi r / PRISM_SIDES (4.7 mm at r = 30 mm) onto a face once a
trial starts. The prism's vertices lie half a side off the cylinder's x and y axes, so that
faces, not edges, face along them: a cylinder laid on its side with its body y axis vertical
(as :meth:`mjxgrasp.Scene.from_objects` lays objects) rests on a face, where on an edge it would
balance until a trial's numerical noise tipped it. The cylinder itself stays, collision-free,
as the render geom the seal check and the depth cameras see, and it carries the mass.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

__all__ = ["PRISM_SIDES", "prism_hulls"]

#: Sides of the prism hull a cylinder collides as (MJX allows at most 20 vertices per face).
PRISM_SIDES = 20


def prism_hulls(root: ET.Element) -> None:
    """In an MJCF document ``root`` (changed in place): make every colliding cylinder geom
    render-only and add its inscribed prism hull (massless, group 3) beside it."""
    assets = root.find("asset")
    if assets is None:
        assets = ET.SubElement(root, "asset")
    parents = {child: parent for parent in root.iter() for child in parent}
    angle = 2 * np.pi * (np.arange(PRISM_SIDES) + 0.5) / PRISM_SIDES     # faces, not edges, on the body's x and y
    for k, geom in enumerate([g for g in root.iter("geom") if g.get("type") == "cylinder"]):
        if geom.get("contype") == "0" and geom.get("conaffinity") == "0":
            continue
        radius, half = (float(v) for v in geom.get("size").split()[:2])
        ring = np.stack([radius * np.cos(angle), radius * np.sin(angle)], 1)
        verts = np.concatenate([np.c_[ring, np.full(PRISM_SIDES, z)] for z in (-half, half)])
        mesh = f"cylinder_prism{k}"
        ET.SubElement(assets, "mesh", name=mesh, vertex=" ".join(f"{v:.9g}" for v in verts.ravel()))
        hull = ET.Element("geom", {key: v for key, v in geom.attrib.items()
                                   if key not in ("name", "type", "size", "mass", "density", "rgba", "group")})
        hull.set("name", f"{geom.get('name', mesh)}_prism")
        hull.set("type", "mesh")
        hull.set("mesh", mesh)
        hull.set("mass", "0")
        hull.set("group", "3")
        parent = parents[geom]
        parent.insert(list(parent).index(geom) + 1, hull)
        geom.set("contype", "0")
        geom.set("conaffinity", "0")
