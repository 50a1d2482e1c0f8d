"""An on-disk cache of what every process would otherwise rebuild (the body model's arrays, the
decimated reference): paid once per machine instead of once per process.

Where: ``$AVATAR_STEPS_CACHE``, else ``$XDG_CACHE_HOME/avatar_steps``, else
``~/.cache/avatar_steps``. Each entry is a folder of ``.npy`` files named by a key (its
settings, the model data's digest and :data:`VERSION`), read memory-mapped. An entry is written
into a temporary sibling and renamed into place, so that a reader sees a whole entry or none
and concurrent jobs writing the same entry all succeed (the first rename wins, the others drop
their copy). A cache that cannot be written or read is skipped: the work is done instead.
Deleting the folder clears it.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

VERSION = 1  # raised whenever what an entry holds changes meaning
COMPLETE = "complete"  # written last: an entry without it is not read


def cache_dir() -> Path:
    """The cache's folder (it may not exist yet)."""
    env = os.environ.get("AVATAR_STEPS_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "avatar_steps"


def key(*parts) -> str:
    """A short digest of an entry's settings (their ``repr``) and :data:`VERSION`."""
    return hashlib.sha256(repr((VERSION, *parts)).encode()).hexdigest()[:24]


def load(name: str, digest: str, mmap: bool = True) -> dict | None:
    """The arrays of entry ``name-digest`` (memory-mapped, read-only), or None when absent or unreadable."""
    d = cache_dir() / f"{name}-{digest}"
    if not (d / COMPLETE).is_file():
        return None
    try:
        return {p.stem: np.load(p, mmap_mode="r" if mmap else None, allow_pickle=False) for p in d.glob("*.npy")}
    except (OSError, ValueError):
        return None


def store(name: str, digest: str, arrays: dict) -> bool:
    """Write entry ``name-digest`` (atomically: a temporary folder renamed); False when it could not."""
    root = cache_dir()
    final = root / f"{name}-{digest}"
    if (final / COMPLETE).is_file():
        return True
    tmp = None
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
        for k, v in arrays.items():
            np.save(tmp / f"{k}.npy", np.asarray(v), allow_pickle=False)
        (tmp / COMPLETE).write_text("")
        os.rename(tmp, final)  # fails when another job's copy is already there: keep that one
        return True
    except OSError:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        return (final / COMPLETE).is_file()


@lru_cache(maxsize=1)
def anny_io():
    """body-models' Anny loader module, imported without importing huggingface_hub.

    body-models imports huggingface_hub (and its HTTP stack) for downloads it never makes here:
    0.1 to 0.15 s of every process that uses the body model. While the library is imported, a
    stand-in module offers the one name it takes (``hf_hub_download``, which imports the real
    library if ever called); it is removed from ``sys.modules`` right after, so that any later
    ``import huggingface_hub`` gets the real one."""
    import sys
    import types

    if "body_models" in sys.modules or "huggingface_hub" in sys.modules:
        from body_models.anny import _io

        return _io

    def hf_hub_download(*args, **kwargs):
        import importlib

        return importlib.import_module("huggingface_hub").hf_hub_download(*args, **kwargs)

    stub = types.ModuleType("huggingface_hub")
    stub.hf_hub_download = hf_hub_download
    sys.modules["huggingface_hub"] = stub
    try:
        from body_models.anny import _io
        from body_models.anny import numpy as _  # noqa: F401 - the model class, under the stand-in too
    finally:
        if sys.modules.get("huggingface_hub") is stub:
            del sys.modules["huggingface_hub"]
    return _io


@lru_cache(maxsize=4)
def anny_digest(path: Path) -> str:
    """The body model data's key: body-models' version and that library's own digest of the
    data files it reads (the mesh, the rig, the shape targets)."""
    from importlib.metadata import version

    _io = anny_io()

    return key(version("body-models"), _io._cache_file_stem(Path(path), "default", True, True))


def anny_assets(path: Path):
    """body-models' AnnyAssets for the data at ``path``, through this cache (keyed by
    the library's version and its own digest of the data files)."""
    import dataclasses

    _io = anny_io()
    from body_models._common.kinematics import KinematicTree
    from body_models._common.skinning import CompactSkinning

    digest = anny_digest(path)
    arrays = load("anny", digest)
    if arrays is None:
        a = _io.load_model_data_numpy(path)
        arrays = {f.name: v for f in dataclasses.fields(a) if isinstance(v := getattr(a, f.name), np.ndarray)}
        arrays.update(
            skin_joint_indices=a.compact_skinning.joint_indices,
            skin_joint_weights=a.compact_skinning.joint_weights,
            bone_labels=np.array(a.bone_labels),
            parents=np.array(a.kinematic_tree.parents, np.int64),
        )
        store("anny", digest, arrays)
    kw = {
        k: v
        for k, v in arrays.items()
        if k not in ("skin_joint_indices", "skin_joint_weights", "bone_labels", "parents")
    }
    return _io.AnnyAssets(
        **kw,
        compact_skinning=CompactSkinning(arrays["skin_joint_indices"], arrays["skin_joint_weights"]),
        bone_labels=[str(b) for b in arrays["bone_labels"]],
        kinematic_tree=KinematicTree.from_parents(arrays["parents"].tolist()),
        anchors=_io.build_anchors(dtype=arrays["template_vertices"].dtype),
    )
