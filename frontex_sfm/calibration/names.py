"""COLMAP image names of calibrated photos: paths relative to an images folder.

COLMAP names images by their path relative to the image folder (``colmap gui --image_path``,
``image_undistorter``, and frontex's own ``--images`` all expect that), so a model written with
absolute paths cannot be opened with the photos elsewhere. The folder is ``--images`` when given;
by default the correspondence file's folder when every photo path in it is written relative and
stays inside it (the names are then the paths as written), else (absolute paths, ``../``) the
photos' common folder. Paths are
compared lexically (normalised, symlinks not followed): the photos need not exist when the file
gives their sizes.
"""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath

from ..cameras.correspondences import Correspondences
from ..errors import FrontexError


def _absolute(path: Path) -> Path:
    return Path(os.path.normpath(os.path.abspath(os.path.expanduser(str(path)))))


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.relative_to(folder)
    except ValueError:
        return False
    return True


def image_names(corr: Correspondences, images: str | Path | None = None) -> tuple[Path, dict[str, str]]:
    """(images folder (absolute), photo name in the file -> COLMAP image name (POSIX separators)).

    Raises:
        FrontexError: with ``images`` given, a photo that is not inside it (naming the photo, its
            path and the folder).
    """
    folder = _absolute(corr.source.parent)
    paths = {p.name: _absolute(p.image_path if p.image_path is not None else folder / p.name)
             for p in corr.photos}
    if images is not None:
        root = _absolute(Path(images))
        outside = [name for name, path in paths.items() if not _inside(path, root) or path == root]
        if outside:
            shown = "; ".join(f"{n!r} ({paths[n]})" for n in outside[:5])
            more = f" and {len(outside) - 5} more" if len(outside) > 5 else ""
            raise FrontexError(
                f"{corr.source}: photo(s) {shown}{more} are not inside the images folder {root} "
                "(--images); a COLMAP image name is the photo's path relative to that folder. "
                "Give the folder that holds all the photos (it may have sub-folders), or fix the "
                "photo paths.")
    elif all(not Path(name).expanduser().is_absolute() and _inside(path, folder) and path != folder
             for name, path in paths.items()):
        root = folder
    else:
        root = Path(os.path.commonpath([str(p.parent) for p in paths.values()]))
    names = {name: PurePosixPath(*path.relative_to(root).parts).as_posix() for name, path in paths.items()}
    seen: dict[str, str] = {}
    for name, colmap_name in names.items():
        if colmap_name in seen:
            raise FrontexError(f"{corr.source}: photos {seen[colmap_name]!r} and {name!r} are the same "
                               f"file ({root / colmap_name}). Merge their points into one entry.")
        seen[colmap_name] = name
    return root, names
