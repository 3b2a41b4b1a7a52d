"""The headless commands' backdrop, drawn by the renderer itself: every diffuse mesh (an occluder with
a SurfaceLook, core/backdrop.py) shaded as the reflected points are, over the world's image.
Blender's own viewport drawing (an offscreen draw_view3d) cost 90-130 ms a 256 px frame on llvmpipe,
most of the frame; these batches are built once per mesh and kept through moves, as the renderer's.
"""

from __future__ import annotations

from collections.abc import Callable

import gpu
import numpy as np
from gpu_extras.batch import batch_for_shader

from ... import gpu_shaders
from ..core.backdrop import corner_arrays
from ..core.frame import Occluder, shape_of
from .targets import GPU_CLOCK, saved_state

# The longest side of an image texture as the backdrop uploads it (RGBA32F: 64 MiB at this size);
# larger images are read every few texels.
MAX_TEXTURE_PX = 2048


class Backdrop:
    """The backdrop's batches and textures, kept while frames name the same mesh (by its key, or its
    shape key through rigid moves); the renderer owns one and ends its frames."""

    def __init__(self) -> None:
        self._kept: dict[object, tuple[gpu.types.GPUBatch, gpu.types.GPUTexture | None, np.ndarray]] = {}
        self._used: set = set()
        self._world: gpu.types.GPUBatch | None = None  # the world pass' one triangle

    def _entry(
        self, o: Occluder, shader: gpu.types.GPUShader
    ) -> tuple[gpu.types.GPUBatch, gpu.types.GPUTexture | None, np.ndarray]:
        """(batch, texture or None, the rigid motion from the batch's vertices to this frame's)."""
        shape, pose = shape_of(o)
        key = None if shape is None else (shape, o.look.textured)
        hit = self._kept.get(key) if key is not None else None
        if hit is not None:
            self._used.add(key)
            return hit[0], hit[1], pose @ np.linalg.inv(hit[2])
        c = corner_arrays(o.vertices, o.faces, o.look)
        # The variant's attributes (gpu_shaders.backdrop_name): colours, or a texture's coordinates.
        attrs = {"pos": c.positions, "nrm": c.normals}
        attrs |= {"uv": c.uvs} if o.look.textured else {"col": c.colors}
        batch = batch_for_shader(shader, "TRIS", attrs, indices=c.indices)
        tex = None
        if o.look.textured:
            img = np.asarray(o.look.texture)
            step = -(-max(img.shape[:2]) // MAX_TEXTURE_PX)  # a context's detail, not a 1 GiB upload
            img = np.ascontiguousarray(img[::step, ::step], np.float32)
            if img.shape[2] == 3:
                img = np.concatenate([img, np.ones((*img.shape[:2], 1), np.float32)], axis=2)
            h, w = img.shape[:2]
            tex = gpu.types.GPUTexture(
                (w, h), format="RGBA32F", data=gpu.types.Buffer("FLOAT", img.size, img.ravel())
            )
        if key is not None:
            self._kept[key] = (batch, tex, pose)
            self._used.add(key)
        return batch, tex, np.eye(4)

    def draw(
        self,
        occluders: list[Occluder],
        view_proj: np.ndarray,
        to_frame: np.ndarray,
        output: str,
        frame_ubo: gpu.types.GPUUniformBuf,
        samplers: dict[str, gpu.types.GPUTexture],
        mat: Callable[[np.ndarray], object],
    ) -> int:
        """Draw the occluders that have a look into the bound framebuffer, which holds their depth
        already (renderer.draw_depth: each pixel is shaded once, not once per layer), shaded as the
        forward phase shades its points: ``frame_ubo`` its frame block, ``to_frame`` world to its
        relative coordinates, ``samplers`` lights_tex (frame-relative), shadow_tex, shadow_tab,
        brdf_tex and view_lut_tex. Returns how many were drawn."""
        drawn = 0
        vp = np.asarray(view_proj, np.float64)
        with saved_state():
            gpu.state.depth_test_set("LESS_EQUAL")
            gpu.state.depth_mask_set(False)
            gpu.state.blend_set("NONE")
            for o in occluders:
                if o.look is None:
                    continue
                shader = gpu_shaders.get(gpu_shaders.backdrop_name(output, o.look.textured))
                batch, tex, motion = self._entry(o, shader)
                shader.bind()
                shader.uniform_block("frame", frame_ubo)
                for name, sampler in samplers.items():
                    shader.uniform_sampler(name, sampler)
                if tex is not None:
                    shader.uniform_sampler("base_tex", tex)
                placed = o.to_world() @ motion
                shader.uniform_float("viewproj", mat(vp @ placed))  # depth_only's product
                rows = (to_frame @ placed)[:3]
                for axis, row in zip("xyz", rows, strict=True):
                    shader.uniform_float(f"model_{axis}", tuple(float(x) for x in row))
                shader.uniform_float("gloss", o.look.gloss_uniform())
                shader.uniform_float("emission", (*o.look.emission, 0.0))
                with GPU_CLOCK:
                    batch.draw(shader)
                drawn += 1
        return drawn

    def draw_world(
        self,
        inv_view_proj: np.ndarray,
        output: str,
        samplers: dict[str, gpu.types.GPUTexture],
        mat: Callable[[np.ndarray], object],
    ) -> None:
        """The world image over the whole bound framebuffer, depth neither tested nor written (the
        meshes are drawn over it); ``samplers``: env_tex, view_lut_tex, lights_tex."""
        shader = gpu_shaders.get(gpu_shaders.backdrop_name(output, world=True))
        if self._world is None:
            self._world = batch_for_shader(shader, "TRIS", {"pos": [(-1.0, -1.0), (3.0, -1.0), (-1.0, 3.0)]})
        with saved_state():
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)
            gpu.state.blend_set("NONE")
            shader.bind()
            shader.uniform_float("inv_viewproj", mat(inv_view_proj))
            for name, sampler in samplers.items():
                shader.uniform_sampler(name, sampler)
            with GPU_CLOCK:
                self._world.draw(shader)

    def end_frame(self) -> None:
        """Let go of the batches no frame used since the last end (moved, edited or deleted meshes)."""
        for k in [k for k in self._kept if k not in self._used]:
            del self._kept[k]
        self._used = set()

    def free(self) -> None:
        self._kept.clear()
        self._used = set()
        self._world = None
