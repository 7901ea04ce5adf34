"""Fit one enclosing capsule to each link's mesh, so that a mesh robot runs the laws on the compiled path.

    python -m models.fit_capsules ARM.urdf [--out FITTED.urdf]

reads a URDF, and for every link whose collision geometry is a mesh (or, with no collision geometry,
whose visual geometry is) writes a copy of the URDF in which that link's collision geometry is one
capsule enclosing all of its meshes' vertices; visuals, joints, limits and primitive shapes are
kept. The default output is `ARM_capsules.urdf` beside the input, so relative mesh paths still
resolve. Use the fitted file in the model directives of the pair: the laws (and the clearance the
runs report, SceneGraph's distance between those capsules) then see a conservative stand-in of each
link, never a smaller one.

The fit (conservative by construction): the capsule's axis is the vertices' principal axis; its
radius r the largest distance of a vertex from that axis; its segment [a, b] along the axis the
shortest one for which every vertex lies within r of it (a vertex at axial position t and axial
distance ρ needs b ≥ t − √(r² − ρ²) and a ≤ t + √(r² − ρ²)). Meshes are read with trimesh, which reads
OBJ, STL and COLLADA (Drake's own reader takes OBJ alone, and robot descriptions ship STL and DAE).
"""

from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class FitError(ValueError):
    """A model that cannot be fitted: the message names the file or link, in one line."""


@dataclass
class Capsule:
    center: np.ndarray  # [m] in the link frame
    axis: np.ndarray  # unit
    length: float  # of the segment [m]
    radius: float  # [m]

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance of each point (N, 3) from the capsule's segment (≤ radius: inside)."""
        t = np.clip((points - self.center) @ self.axis, -0.5 * self.length, 0.5 * self.length)
        return np.linalg.norm(points - (self.center + t[:, None] * self.axis), axis=1)


def fit_capsule(points: np.ndarray) -> Capsule:
    """The enclosing capsule of `points` (N, 3) described in the module docstring."""
    points = np.asarray(points, dtype=float)
    mean = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - mean, full_matrices=False)
    axis = vt[0] / np.linalg.norm(vt[0])
    t = (points - mean) @ axis
    rho = np.linalg.norm((points - mean) - t[:, None] * axis, axis=1)
    r = float(rho.max())
    reach = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
    b, a = float((t - reach).max()), float((t + reach).min())
    if a > b:  # shorter than wide: a sphere about the segment's middle
        m = 0.5 * (a + b)
        center = mean + m * axis
        return Capsule(center, axis, 0.0, float(np.linalg.norm(points - center, axis=1).max()))
    return Capsule(mean + 0.5 * (a + b) * axis, axis, b - a, r)


def _pose(origin) -> np.ndarray:
    from pydrake.math import RigidTransform, RollPitchYaw
    xyz = [float(x) for x in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
    rpy = [float(x) for x in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
    return RigidTransform(RollPitchYaw(rpy), xyz).GetAsMatrix4()


def _resolve(filename: str, urdf: Path) -> Path:
    if filename.startswith("file://"):
        return Path(filename[len("file://"):])
    if filename.startswith("package://"):
        from pydrake.multibody.parsing import PackageMap
        package, _, rest = filename[len("package://"):].partition("/")
        packages = PackageMap.MakeEmpty()
        for folder in (urdf.parent, *urdf.parents):
            if (folder / "package.xml").is_file():
                packages.AddPackageXml(str(folder / "package.xml"))
        if not packages.Contains(package):
            raise FitError(f"{urdf.name}: mesh {filename!r}: no package {package!r} in a package.xml beside or "
                           "above it")
        return Path(packages.GetPath(package)) / rest
    path = Path(filename)
    return path if path.is_absolute() else urdf.parent / path


def _mesh_points(element, urdf: Path) -> np.ndarray | None:
    """The vertices (N, 3) in the link frame of a <collision> or <visual> holding a mesh, else None."""
    import trimesh
    mesh = element.find("geometry/mesh")
    if mesh is None:
        return None
    path = _resolve(mesh.get("filename", ""), urdf)
    if not path.is_file():
        raise FitError(f"{urdf.name}: mesh file {str(path)!r} does not exist")
    try:
        loaded = trimesh.load(str(path), force="mesh")
    except Exception as e:  # trimesh raises many kinds for a file it cannot read
        why = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise FitError(f"{urdf.name}: cannot read mesh {path.name}: {why}") from None
    vertices = np.asarray(loaded.vertices, dtype=float)
    if len(vertices) < 4:
        raise FitError(f"{urdf.name}: mesh {path.name} has {len(vertices)} vertices")
    scale = np.array([float(x) for x in mesh.get("scale", "1 1 1").split()])
    X = _pose(element.find("origin"))
    return (X[:3, :3] @ (vertices * scale).T).T + X[:3, 3]


def _capsule_element(link: str, c: Capsule) -> ET.Element:
    from pydrake.math import RollPitchYaw, RotationMatrix
    rpy = RollPitchYaw(RotationMatrix.MakeFromOneVector(c.axis, 2)).vector()
    col = ET.Element("collision", name=f"{link}_fitted_capsule")
    ET.SubElement(col, "origin", xyz=" ".join(f"{x:.9g}" for x in c.center), rpy=" ".join(f"{x:.9g}" for x in rpy))
    geometry = ET.SubElement(col, "geometry")
    ET.SubElement(geometry, "capsule", radius=f"{c.radius:.9g}", length=f"{c.length:.9g}")
    return col


def fit_urdf(urdf: Path) -> tuple[str, dict]:
    """(the fitted URDF's text, {link: Capsule}) of a URDF file (see the module docstring)."""
    try:
        tree = ET.parse(urdf)
    except (OSError, ET.ParseError) as e:
        raise FitError(f"cannot read {urdf.name}: {e}") from None
    fitted = {}
    for link in tree.getroot().iter("link"):
        name = link.get("name")
        collisions = link.findall("collision")
        meshes = [e for e in collisions if e.find("geometry/mesh") is not None]
        source = meshes or ([e for e in link.findall("visual") if e.find("geometry/mesh") is not None]
                            if not collisions else [])
        if not source:
            continue
        points = np.concatenate([_mesh_points(e, urdf) for e in source])
        fitted[name] = fit_capsule(points)
        for e in meshes:
            link.remove(e)
        link.append(_capsule_element(name, fitted[name]))
    if not fitted:
        raise FitError(f"{urdf.name} has no link with a mesh: nothing to fit")
    ET.indent(tree)
    text = ET.tostring(tree.getroot(), encoding="unicode")
    return (f'<?xml version="1.0"?>\n<!-- Generated by models/fit_capsules.py from {urdf.name}: one enclosing capsule '
            f'per mesh link; do not edit. -->\n{text}\n'), fitted


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("urdf", type=Path, help="the arm's (or robot's) URDF with mesh geometry")
    parser.add_argument("--out", type=Path, help="the fitted URDF (default: NAME_capsules.urdf beside the input)")
    args = parser.parse_args(argv)
    out = args.out or args.urdf.with_name(args.urdf.stem + "_capsules.urdf")
    try:
        if not args.urdf.is_file():
            raise FitError(f"{str(args.urdf)!r} does not exist")
        text, fitted = fit_urdf(args.urdf)
        out.write_text(text)
    except FitError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: --out {str(out)!r}: {e.strerror}", file=sys.stderr)
        return 2
    for name, c in fitted.items():
        print(f"{name:16s} capsule radius {c.radius:.4f} m, length {c.length:.4f} m")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
