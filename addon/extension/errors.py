"""The add-on's user-facing error (the operators report it; nothing else reaches Blender)."""


class FaceSketchError(Exception):
    """A user-facing error: reported with self.report({'ERROR'}) and the operator cancels."""
