"""ivray: render, read and convert Open Inventor (.iv) and VRML 1.0 scenes, without OpenGL.

The ray caster of the ``ivray`` command, as a Python module. Images are float32 numpy arrays
holding the numbers ``ivray render`` writes to PFM or EXR files with the same options.

>>> import ivray
>>> image = ivray.render("examples/lecture.iv", size=(64, 48))   # (48, 64, 3) float32
>>> scene = ivray.Scene.load("examples/lecture.iv")               # read once ...
>>> views = [scene.render(size=(64, 48), camera={"azimuth": a}) for a in (0, 90, 180)]
>>> doc = ivray.read("examples/lecture.iv")                       # nodes, fields, DEF names
>>> text = ivray.cat("examples/lecture.iv")                       # canonical V2.1 ASCII

Everything that takes a scene takes a path (str or os.PathLike), the text of a scene (a str
starting with ``#Inventor`` or ``#VRML``) or its bytes. Errors are exceptions:
``ivray.ParseError`` (a ValueError with ``file``, ``line``, ``column``) for a file that cannot
be read, ``ivray.SceneError`` (a ValueError) for one that cannot be rendered, OSError for a
file that cannot be opened, TypeError or ValueError for a bad argument. Warnings are issued
as ``ivray.SceneWarning``.
"""

from ._ivray import (
    Node,
    ParseError,
    Scene,
    SceneDocument,
    SceneError,
    SceneWarning,
    __version__,
    cat,
    read,
    render,
)

__all__ = [
    "Node",
    "ParseError",
    "Scene",
    "SceneDocument",
    "SceneError",
    "SceneWarning",
    "__version__",
    "cat",
    "read",
    "render",
]
