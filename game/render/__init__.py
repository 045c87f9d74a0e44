"""Rendering: batched forward renderer (moderngl), camera, GPU resource owner, shader loader, defaults."""
from .camera import Camera, gl_bytes, look_at, orthographic, perspective
from .gpu import GpuResources
from .packing import pack_mesh, pack_meshes
from .renderer import RenderStats, Renderer
from .settings import RenderSettings
from .shaders import ShaderError, load_program, program_names

__all__ = ["Camera", "GpuResources", "RenderSettings", "RenderStats", "Renderer", "ShaderError", "gl_bytes",
           "load_program", "look_at", "orthographic", "pack_mesh", "pack_meshes", "perspective", "program_names"]
