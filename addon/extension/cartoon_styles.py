"""The cartoon style library in Blender (issue 17): the bundled CS-faces and the designer's
own folders (Preferences > Cartoon face folders), the scene's list of styles with one weight
each (Cartoon > Blend styles), and the (CsFace, weight) blend Make Cartoon solves."""

from pathlib import Path

import bpy

from . import preferences
from .errors import FaceSketchError
from facesketch.core import cartoon
from facesketch.core import options
from facesketch.core import session as _session

#: Loaded CS-faces by the size and mtime of face.obj and of its texture: a style is read once
#: until either file changes.
_LOADED: dict = {}


def designer_folders(context=None) -> list[str]:
    """The folders in the preference, split at ';' (blank entries dropped), ``//`` paths made
    absolute (relative to the .blend file, as Blender's file paths)."""
    prefs = preferences.get(context)
    text = getattr(prefs, "cs_face_folders", "") if prefs is not None else ""
    return [bpy.path.abspath(p.strip()) for p in text.split(";") if p.strip()]


def library(context=None, problems: list | None = None) -> list[tuple[str, str, Path]]:
    """Every CS-face to offer: (identifier, label, face.obj path), the bundled ones first
    (identifier = their name, as before), then the designer's (identifier = the path).
    Unreadable folders are named in ``problems`` (cartoon.find_cs_faces)."""
    out = [(name, name.capitalize(), path) for name, path in _session.Session.bundled_cs_faces()]
    seen = {p.resolve() for _i, _l, p in out}
    for name, path in cartoon.find_cs_faces(designer_folders(context), problems):
        if path.resolve() in seen:
            continue
        seen.add(path.resolve())
        out.append((str(path), f"{name} ({path.parent.parent.name})", path))
    return out


#: The last library listed for the menus, and what it was listed from (see ``cached_library``).
_LIBRARY: dict = {"key": None, "items": []}


def _library_key(context=None) -> tuple:
    """What the menus' library is listed from: the preference's text and the .blend's path (a
    ``//`` folder is relative to it). No file system call: a redraw stats nothing."""
    prefs = preferences.get(context)
    return (getattr(prefs, "cs_face_folders", "") if prefs is not None else "",
            bpy.data.filepath)


def cached_library(context=None) -> list[tuple[str, str, Path]]:
    """``library`` for menus drawn on every redraw: listed again only when the preference's
    folders (or the .blend's path) change, or by the explicit refresh (``refresh``: Refresh
    Cartoon Styles, turning on Blend styles), so a redraw reads no file and stats no folder: a
    face added to a folder appears in the menus after Refresh."""
    key = _library_key(context)
    if key != _LIBRARY["key"]:
        _LIBRARY["items"] = library(context)
        _LIBRARY["key"] = key
    return _LIBRARY["items"]


def refresh(scene, context=None) -> list[str]:
    """Fill the scene's style list from the library, keeping the weights already set (the
    menus' cached library is this listing from now on). Returns the problems met (folders
    that cannot be read), for the caller to report."""
    problems: list[str] = []
    s = scene.facesketch
    old = {st.path: st.weight for st in s.cartoon_styles}
    lib = library(context, problems)
    _LIBRARY["items"], _LIBRARY["key"] = lib, _library_key(context)  # the menus' too
    s.cartoon_styles.clear()
    for _ident, label, path in lib:
        st = s.cartoon_styles.add()
        st.name = label
        st.path = str(path)
        st.weight = old.get(str(path), 0.0)
    return problems


def _stamp(p: Path):
    st = p.stat()
    return st.st_size, st.st_mtime_ns


def load(path, rec):
    """The style's CS-face, read again when its face.obj or its texture changed."""
    p = Path(path)
    try:
        obj = _stamp(p)
        tex = cartoon.texture_beside(p)
        tex_stamp = (str(tex), *_stamp(tex)) if tex is not None else None
    except (OSError, ValueError):
        raise FaceSketchError(f"{p}: the style's CS-face file is gone (Refresh the list)") from None
    key = (str(p.resolve()), obj, tex_stamp, rec.triangles.shape)
    if key not in _LOADED:
        if len(_LOADED) > 32:
            _LOADED.clear()
        _LOADED[key] = cartoon.load_cs_face(p, rec.triangles, rec.fs)  # ValueError naming it
    return _LOADED[key]


def chosen_blend(scene, rec) -> list:
    """The styles with a weight > 0 as (CsFace, weight), checked by the core (weights summing to
    at most 1 within options.WEIGHT_SUM_TOLERANCE, a float32 sum just above 1 rescaled to 1)."""
    chosen = [(st.path, st.weight) for st in scene.facesketch.cartoon_styles if st.weight > 0.0]
    if not chosen:
        raise FaceSketchError("no style has a weight: set one or more in Cartoon > Blend styles")
    try:
        weights = options.check_weights([w for _p, w in chosen], [p for p, _w in chosen])
        return cartoon.check_blend_weights([(load(p, rec), w)
                                            for (p, _w), w in zip(chosen, weights)])
    except ValueError as exc:
        raise FaceSketchError(str(exc)) from None
