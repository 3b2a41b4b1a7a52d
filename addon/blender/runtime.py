"""The add-on's state while it is registered: one object, made by ``register()``, dropped by ``unregister()``.

It holds numpy arrays, names and GPU buffers only, never a bpy object, so undo, file loads and deleted
objects cannot leave a stale reference behind. The viewport overlay, the live updates and the debug
views all read and write this one object instead of module-level dicts of their own.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .mesh_cache import MeshCache
from .scene_cache import SceneCache

if TYPE_CHECKING:
    from .scene_cache import SamplingJob

FPS_FRAMES = 30


@dataclass
class Runtime:
    """Everything the add-on keeps between frames and events."""

    cache: SceneCache = field(default_factory=SceneCache)  # sampled points and kd-trees by object name
    meshes: MeshCache = field(default_factory=MeshCache)  # evaluated meshes between viewport frames
    # The viewport's gpu.renderer.ReflectionRenderer (its GPU buffers), made by the first frame drawn;
    # typed loosely so that this room does not import the GPU one.
    renderer: Any = None
    error: str | None = None  # the message that turned the overlay off
    frames: int = 0
    reports: int = 0  # messages sent to the info area (one per error)
    times: deque = field(default_factory=lambda: deque(maxlen=FPS_FRAMES))  # frame end times (s)
    scene: str | None = None  # name of the scene last drawn
    # Live updates: objects whose resample waits for the debounce, and resamples running in steps.
    pending: set[str] = field(default_factory=set)
    jobs: list[tuple[str, SamplingJob]] = field(default_factory=list)
    depsgraph_scene: str | None = None  # the scene of the last depsgraph update (scene switches)
    # The mouse over a 3D viewport, kept by c3rc.track_hover: (region pointer, x, y) or None.
    hover: tuple[int, int, int] | None = None
    hover_tracking: bool = False

    def release_gpu(self) -> None:
        """Free the renderer's GPU buffers but keep the sampled points (overlay off, scene switch)."""
        if self.renderer is not None:
            self.renderer.free()
        self.renderer = None


_current: Runtime | None = None


def get() -> Runtime:
    """The runtime; one is made on first use (tests and headless scripts that never call register)."""
    global _current
    if _current is None:
        _current = Runtime()
    return _current


def exists() -> bool:
    return _current is not None


def drop() -> None:
    """Free GPU buffers and forget everything (file load, unregister)."""
    global _current
    if _current is not None:
        _current.release_gpu()
        _current.meshes.clear()
        _current.cache.clear()
    _current = None
