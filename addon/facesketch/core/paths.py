"""Where the project finds its inputs and writes its outputs (bpy-free)."""

from __future__ import annotations

import os
from pathlib import Path

#: The checkout (or the unpacked add-on) this file belongs to.
PACKAGE_DIR = Path(__file__).resolve().parent.parent
REPO_DIR = PACKAGE_DIR.parent.parent


def project_data_dir() -> Path:
    """The project's own committed data (``data/`` of the checkout, or the add-on's copy)."""
    bundled = PACKAGE_DIR / "data"
    if (bundled / "landmarks83.json").is_file():
        return bundled
    return REPO_DIR / "data"


def data_dir(explicit: os.PathLike | str | None = None) -> Path:
    """The open source data: ``explicit``, else ``$FACESKETCH_DATA``, else ``../shared/data``."""
    if explicit:
        return Path(explicit)
    env = os.environ.get("FACESKETCH_DATA")
    if env:
        return Path(env)
    return REPO_DIR.parent / "shared" / "data"


def model_dir(explicit: os.PathLike | str | None = None,
              bundled: os.PathLike | str | None = None) -> Path:
    """The model (a bundle, or a built model holding one), resolved one way for the command
    line and the add-on: ``explicit`` (``~`` expanded), else ``bundled`` when it exists (the
    installed extension's bundle), else ``$FACESKETCH_MODEL``, else ``bundled`` (named in the
    error) or the checkout's ``build/model``."""
    if explicit and str(explicit).strip():
        return Path(os.path.expanduser(str(explicit).strip()))
    if bundled is not None and Path(bundled).exists():
        return Path(bundled)
    env = os.environ.get("FACESKETCH_MODEL")
    if env:
        return Path(env)
    return Path(bundled) if bundled is not None else REPO_DIR / "build" / "model"
