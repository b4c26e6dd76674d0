"""URDF collision geometry: mesh files, their convex hulls, and surface samples.

The world model treats each link's collision geometry as the convex hull of its collision mesh
(the Panda meshes shipped with pybullet are already nearly convex). The sphere model, the python-fcl
checker and the coverage test all read the geometry through this module, so they agree on it.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation


def pybullet_data_path() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath())


@dataclass(frozen=True)
class LinkHull:
    """Convex hull of one link's collision geometry, in the link frame.

    ``equations`` are the hull's facet planes ``n·x + b <= 0`` inside (scipy convention).
    """

    link: str
    vertices: np.ndarray   # (V,3) hull vertices
    faces: np.ndarray      # (F,3) triangles indexing ``vertices``, outward oriented
    equations: np.ndarray  # (F,4)

    def surface_samples(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` points uniformly distributed over the hull's surface (area weighted)."""
        tri = self.vertices[self.faces]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        idx = rng.choice(len(tri), size=n, p=area / area.sum())
        u, v = rng.random(n), rng.random(n)
        flip = u + v > 1.0
        u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
        t = tri[idx]
        return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])

    def inside_depth(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to the hull boundary, positive inside, negative outside
        (exact inside; outside it is the largest facet violation, a lower bound on the distance)."""
        return -(points @ self.equations[:, :3].T + self.equations[:, 3]).max(axis=1)


def read_mesh_vertices(path: Path) -> np.ndarray:
    """Vertices of an ``.obj`` (``v`` lines) or ``.stl`` (ASCII or binary) file, (V,3)."""
    suffix = path.suffix.lower()
    if suffix == ".obj":
        rows = [ln.split()[1:4] for ln in path.read_text(errors="replace").splitlines() if ln.startswith("v ")]
        return np.asarray(rows, dtype=float)
    if suffix == ".stl":
        raw = path.read_bytes()
        if raw[:5] == b"solid" and b"facet" in raw[:1024]:
            rows = [ln.split()[1:4] for ln in raw.decode(errors="replace").splitlines()
                    if ln.strip().startswith("vertex")]
            return np.asarray(rows, dtype=float)
        n = int(np.frombuffer(raw[80:84], dtype="<u4")[0])
        rec = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
        return np.frombuffer(raw[84:84 + n * rec.itemsize], dtype=rec)["v"].reshape(-1, 3).astype(float)
    raise ValueError(f"unsupported mesh format {path.suffix!r} ({path})")


def _origin(elem) -> np.ndarray:
    """4x4 transform of a URDF ``<origin xyz rpy>`` element (identity when absent)."""
    T = np.eye(4)
    if elem is None:
        return T
    xyz = [float(x) for x in elem.get("xyz", "0 0 0").split()]
    rpy = [float(x) for x in elem.get("rpy", "0 0 0").split()]
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()  # URDF rpy = fixed-axis roll, pitch, yaw
    T[:3, 3] = xyz
    return T


def _resolve_mesh(filename: str, urdf: Path) -> Path:
    filename = filename.removeprefix("package://")
    return (urdf.parent / filename).resolve()


@functools.lru_cache(maxsize=8)
def link_hulls(urdf_path: str) -> dict[str, LinkHull]:
    """Convex hull of every link's collision meshes (all ``<collision>`` elements merged), in the
    link frame, with the collision origin and mesh scale applied."""
    urdf = Path(urdf_path)
    root = ET.parse(urdf).getroot()
    hulls: dict[str, LinkHull] = {}
    for link in root.findall("link"):
        pts = []
        for col in link.findall("collision"):
            mesh = col.find("geometry/mesh")
            if mesh is None:
                continue  # primitives are not used by the robots shipped here
            v = read_mesh_vertices(_resolve_mesh(mesh.get("filename"), urdf))
            v = v * np.array([float(s) for s in mesh.get("scale", "1 1 1").split()])
            T = _origin(col.find("origin"))
            pts.append(v @ T[:3, :3].T + T[:3, 3])
        if not pts:
            continue
        pts = np.unique(np.vstack(pts), axis=0)
        hull = ConvexHull(pts)
        vidx = hull.vertices
        remap = -np.ones(len(pts), dtype=int)
        remap[vidx] = np.arange(len(vidx))
        verts = pts[vidx]
        faces = remap[hull.simplices]
        # orient every triangle outward so the fcl convex and the area sampling agree
        normal = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
        wrong = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0
        faces[wrong] = faces[wrong][:, [0, 2, 1]]
        hulls[link.get("name")] = LinkHull(link.get("name"), verts, faces, hull.equations.copy())
    return hulls
