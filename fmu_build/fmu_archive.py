"""Rewriting a built FMU in place: every step of the build after pythonfmu's (the native layer,
the run-time code, the description's note) changes a few members of the archive."""
from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path


def created_file_mode() -> int:
    """The mode a file the user creates gets: 0666 less the process's umask (0644 under umask
    022). os.umask only reads it by setting it, so it is set back at once."""
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def rewrite_fmu(fmu_path: Path, entries) -> None:
    """Replace the FMU at fmu_path by an archive of entries, (ZipInfo or member name, bytes) in
    order, deflated. Atomic: the new archive is written beside it and renamed over it, so a
    failure leaves the old FMU whole. entries may read the old FMU lazily (a generator). The
    FMU gets the mode of a file the user creates (created_file_mode), not mkstemp's 0600."""
    fmu_path = Path(fmu_path)
    fd, tmp_name = tempfile.mkstemp(prefix=fmu_path.name + ".", suffix=".tmp", dir=str(fmu_path.parent))
    os.close(fd)
    os.chmod(tmp_name, created_file_mode())
    try:
        with zipfile.ZipFile(tmp_name, "w", zipfile.ZIP_DEFLATED) as zout:
            for item, data in entries:
                zout.writestr(item, data)
        os.replace(tmp_name, fmu_path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
