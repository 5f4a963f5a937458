"""lentimux renderer: V+D frames to views, quilt atlases and woven panel images.

The public API, for scripts and notebooks (numpy in, numpy out)::

    from renderer import Renderer, SynthesisSettings, load_frame, load_profile

    profile = load_profile("default")
    frame = load_frame(color="color.png", depth="depth.png").frame
    with Renderer() as gpu:
        result = gpu.render(frame, profile, SynthesisSettings(views=9), atlas=True)
    result.panel, result.atlas, result.layout, result.timings_ms
"""

__version__ = "0.1.0"

PIXELS_REVISION = 3
"""Raised whenever the same frame and settings render other pixels than before (a
method, a hole fill, the weave): ``lentimux batch`` counts it among what decides a
frame, so a shot rendered by an earlier revision is rendered again, never mixed.
2: the hole fill reads its one texel NEAREST; stretch draws the rubber sheet.
3: outputs are written in their format's encoding (a linear EXR frame into a PNG
as sRGB, an sRGB frame into an EXR as linear light), not in the input's; metric
+inf is infinitely far (a sky), not a hole."""

from .atlas import (  # noqa: E402
    AtlasLayout,
    layout_for,
    panel_layout,  # noqa: E402
    quilt_path,
)
from .depth import DepthSpec  # noqa: E402
from .errors import (  # noqa: E402
    GPUError,
    InputError,
    LentimuxError,
    ProfileError,
    RenderInterrupted,
    ShaderError,
)
from .frame import Frame  # noqa: E402
from .loading import LoadedFrame, frame_from_arrays, load_frame  # noqa: E402
from .pipeline import Renderer, RenderResult  # noqa: E402
from .profiles import Profile, load_profile  # noqa: E402
from .views import SynthesisSettings  # noqa: E402

__all__ = [
    "AtlasLayout",
    "DepthSpec",
    "Frame",
    "GPUError",
    "InputError",
    "LentimuxError",
    "LoadedFrame",
    "Profile",
    "ProfileError",
    "RenderInterrupted",
    "RenderResult",
    "Renderer",
    "ShaderError",
    "SynthesisSettings",
    "frame_from_arrays",
    "layout_for",
    "load_frame",
    "load_profile",
    "panel_layout",
    "quilt_path",
]
