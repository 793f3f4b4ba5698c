"""Mesh files a URDF's visuals refer to: which can be loaded, and a copy of the URDF
without those that cannot (a missing file, an unknown package, an http:// URI), so the
viewer draws the arm without them instead of failing."""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Sequence
from urllib.parse import unquote, urlsplit


def resolve_mesh(uri: str, urdf: Path, package_dirs: Sequence[Path]) -> Path | None:
    """The file a mesh `filename` names (package://, file://, absolute or relative to the
    URDF), or None if it does not exist or its scheme is not a local one."""
    parts = urlsplit(uri)
    if parts.scheme == "package":
        rest = unquote(parts.netloc + parts.path)
        found = [Path(d) / rest for d in package_dirs if (Path(d) / rest).is_file()]
        return found[0] if found else None
    if parts.scheme == "file":
        path = Path(unquote(parts.path))
    elif parts.scheme:  # http, https, model, ...: not fetched
        return None
    else:
        path = Path(uri) if Path(uri).is_absolute() else urdf.parent / uri
    return path if path.is_file() else None


def without_missing_meshes(urdf: Path, package_dirs: Sequence[Path]) -> tuple[Path, list[str]]:
    """A temporary copy of the URDF whose visuals all have loadable meshes (relative mesh
    paths made absolute), and the mesh URIs that were dropped (named in a warning)."""
    tree = ET.parse(urdf)
    dropped: list[str] = []
    for link in tree.getroot().findall("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is None:
                continue
            uri = mesh.get("filename", "")
            path = resolve_mesh(uri, urdf, package_dirs)
            if path is None:
                link.remove(visual)
                dropped.append(f"{uri!r} (link '{link.get('name')}')")
            else:
                mesh.set("filename", str(path.resolve()))
    out = Path(tempfile.mkdtemp(prefix="ilc_pin_visual_")) / urdf.name
    tree.write(out)
    return out, dropped


def without_meshes(urdf: Path) -> Path:
    """A temporary copy of the URDF with every mesh visual removed (primitives kept)."""
    tree = ET.parse(urdf)
    for link in tree.getroot().findall("link"):
        for visual in link.findall("visual"):
            if visual.find("geometry/mesh") is not None:
                link.remove(visual)
    out = Path(tempfile.mkdtemp(prefix="ilc_pin_visual_")) / urdf.name
    tree.write(out)
    return out
