"""The per-user cache folder: compiled fast paths (`ilc_pin.sim.fast`) and the stamps of URDF
files already validated (`robot.validate_urdf`). Everything in it can be deleted at any
time; it is rebuilt on demand.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path


def cache_root() -> Path:
    """$ILC_PIN_CACHE, else $XDG_CACHE_HOME/ilc_pin, else ~/.cache/ilc_pin."""
    if os.environ.get("ILC_PIN_CACHE"):
        return Path(os.environ["ILC_PIN_CACHE"])
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "ilc_pin"


def touch(path: Path) -> bool:
    """Create an empty marker file (and its folders below the cache root, real folders
    only); False if the cache is not writable or a link is in the way (never followed)."""
    from ilc_pin.errors import ResultsError
    from ilc_pin.safe_fs import open_write

    try:
        open_write(path, cache_root()).close()
    except (OSError, ResultsError):
        return False
    return True


def marked(path: Path) -> bool:
    """True if the marker `path` exists as a regular file (a link there does not count)."""
    return os.path.isfile(path) and not os.path.islink(path)


def installed_version(package: str) -> str | None:
    """The installed version of a top-level package whose distribution has the same name,
    read from the `<name>-<version>.dist-info` folder beside it: what importlib.metadata
    reports, without importing that module and the email parser behind it (start-up time).
    None if it is not installed; importlib.metadata decides when no single such folder is
    found (e.g. an egg or an editable install)."""
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        return None
    if spec is None or spec.origin is None:
        return None
    origin = Path(spec.origin).parent
    site = origin.parent if spec.submodule_search_locations is not None else origin
    wanted = package.lower().replace("-", "_").replace(".", "_")
    try:
        found = [stem.rpartition("-")[2] for stem in
                 (n[:-len(".dist-info")] for n in os.listdir(site) if n.endswith(".dist-info"))
                 if stem.rpartition("-")[0].lower().replace("-", "_").replace(".", "_") == wanted]
    except OSError:
        found = []
    if len(found) == 1:
        return found[0]
    from importlib import metadata

    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None
