"""Feedback for anything slow: Blender's progress indicator (``window_manager.progress_begin /
update / end``) and a line in the status bar (``WorkSpace.status_text_set``) in every window.

``Progress`` is a context manager for an operator that blocks (first Reconstruct, Make
Cartoon); ``begin`` / ``update`` / ``end`` the same across timer ticks (the texture rebuild in
the background). Without a window (background mode, bpy as a module) the progress calls are
no-ops and there is no status bar: only the console line is printed. ``HISTORY`` keeps the last
events, for the tests.
"""

import collections

import bpy

#: The last feedback events: ("begin", text), ("update", percent), ("status", text or None),
#: ("end", None).
HISTORY = collections.deque(maxlen=200)


def _wm(context=None):
    wm = getattr(context, "window_manager", None) if context is not None else None
    if wm is None:
        wm = getattr(bpy.context, "window_manager", None)
    return wm


def status(text, context=None) -> int:
    """Set (or with None clear) the status-bar text of every window. Returns how many windows
    showed it (0 without a window)."""
    HISTORY.append(("status", text))
    wm = _wm(context)
    n = 0
    for win in (wm.windows if wm is not None else ()):
        ws = win.workspace
        if ws is None:
            continue
        try:
            # status_text_set uses the context's window: give it this one (timers have none)
            with bpy.context.temp_override(window=win):
                ws.status_text_set(text)
            n += 1
        except Exception:  # noqa: BLE001 - feedback is cosmetic
            pass
    return n


def redraw(context=None) -> None:
    """Redraw the 3D views (their sidebar shows the texture rebuild's progress)."""
    wm = _wm(context)
    try:
        for win in (wm.windows if wm is not None else ()):
            for area in (win.screen.areas if win.screen is not None else ()):
                if area.type == 'VIEW_3D':
                    area.tag_redraw()
    except Exception:  # noqa: BLE001 - feedback is cosmetic
        pass


def begin(text, context=None) -> None:
    HISTORY.append(("begin", text))
    print(f"FaceSketch: {text}", flush=True)
    wm = _wm(context)
    try:
        if wm is not None:
            wm.progress_begin(0, 100)
    except Exception:  # noqa: BLE001
        pass
    status(f"FaceSketch: {text}", context)


def update(fraction, text="", context=None) -> None:
    pct = int(round(100 * min(max(float(fraction), 0.0), 1.0)))
    HISTORY.append(("update", pct))
    wm = _wm(context)
    try:
        if wm is not None:
            wm.progress_update(pct)
    except Exception:  # noqa: BLE001
        pass
    if text:
        print(f"FaceSketch: {text}", flush=True)
        status(f"FaceSketch: {text} ({pct}%)", context)
    redraw(context)


def end(context=None) -> None:
    HISTORY.append(("end", None))
    wm = _wm(context)
    try:
        if wm is not None:
            wm.progress_end()
    except Exception:  # noqa: BLE001
        pass
    status(None, context)
    redraw(context)


class Progress:
    """``with Progress(context, "building the cartoon") as progress: progress(0.5, "...")``."""

    def __init__(self, context, text="working", lazy=False):
        """``lazy``: begin (print ``text``, show the progress) only at the first progress call,
        and end only if it began: for "loading the model", which is said only when the model
        is actually loaded (Session.reconstructor reports progress only then)."""
        self.context = context
        self.text = text
        self.lazy = lazy
        self.begun = False

    def __enter__(self):
        if not self.lazy:
            begin(self.text, self.context)
            self.begun = True
        return self

    def __call__(self, fraction, text=""):
        if not self.begun:
            begin(self.text, self.context)
            self.begun = True
        update(fraction, text, self.context)

    def __exit__(self, *exc):
        if self.begun:
            end(self.context)
        return False
