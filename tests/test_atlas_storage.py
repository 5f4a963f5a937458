"""How the atlas texture holds the views: quilt tiles, or (raymarch and sweep, for a
panel alone) side by side per pixel (renderer.atlas.side_by_side, the oracle here).

Either way the views are the same, bit for bit; the panel woven from either is the
same to the 8-bit filter weights; and the atlas read back is the quilt.
"""

from __future__ import annotations

import numpy as np
import pytest

from renderer import Frame, Renderer, SynthesisSettings
from renderer.atlas import AtlasLayout, side_by_side, split, tile_layout
from renderer.profiles import Profile, load_profile
from renderer.scenes import make_scene

STORING_SIDE_BY_SIDE = ("raymarch", "sweep")
_DTYPES = {8: np.uint8, 16: np.uint16, 32: np.float32}


def _profile(
    views: int,
    width: int = 1920,
    height: int = 1080,
    blend: str = "nearest",
    mirror_x: bool = False,
) -> Profile:
    base = load_profile("default")
    return base.model_copy(
        update={
            "views": base.views.model_copy(update={"count": views, "blend": blend}),
            "panel": base.panel.model_copy(
                update={"width": width, "height": height, "mirror_x": mirror_x}
            ),
        }
    )


def _frame(width: int, height: int, bits: int = 8, background: bool = False) -> Frame:
    scene = make_scene("layers", width, height)
    color, nearness = scene.frame()
    if bits != 32:
        color = np.round(color * (2**bits - 1)).astype(_DTYPES[bits])
    if not background:
        return Frame(color, nearness)
    behind_color, behind_nearness = scene.behind_top_layer().frame()
    if bits != 32:
        behind_color = np.round(behind_color * (2**bits - 1)).astype(_DTYPES[bits])
    return Frame(color, nearness, behind_color, behind_nearness)


def _stored_side_by_side(gpu: Renderer, bits: int) -> np.ndarray:
    """The side-by-side texture's texels as they are (no readback path in between)."""
    storage = gpu._atlas_storage
    assert storage is not None and storage.side_by_side
    texture = gpu._textures[storage.texture]
    width, height = texture.size
    texels = np.frombuffer(texture.read(alignment=1), _DTYPES[bits]).reshape(height, width, 4)
    return texels[:, :, :3]


@pytest.mark.parametrize("method", STORING_SIDE_BY_SIDE)
@pytest.mark.parametrize("bits", [8, 16, 32])
def test_both_storages_hold_the_same_views(gpu: Renderer, method: str, bits: int) -> None:
    frame = _frame(480, 270, bits)
    profile = _profile(25, 480, 270)
    settings = SynthesisSettings(views=25, method=method)  # type: ignore[arg-type]
    quilt = gpu.render(frame, profile, settings, panel=False, atlas=True).atlas
    assert quilt is not None and quilt.dtype == _DTYPES[bits]
    gpu.render(frame, profile, settings)
    layout = gpu._atlas_storage.layout if gpu._atlas_storage else None
    assert layout is not None
    np.testing.assert_array_equal(
        _stored_side_by_side(gpu, bits), side_by_side(split(quilt, layout))
    )
    np.testing.assert_array_equal(gpu.read("atlas"), quilt)  # shaders/quilt.frag


@pytest.mark.parametrize(
    "options",
    [{"prefilter": True}, {"holes": "stretch"}, {"background": True}, {"full_size": True}],
    ids=["prefilter", "stretch", "background layer", "full-size views (local ranges)"],
)
def test_raymarch_variants_store_the_same_views(gpu: Renderer, options: dict) -> None:
    options = dict(options)
    frame = _frame(192, 108, background=options.pop("background", False))
    layout = tile_layout(9, 192, 108) if options.pop("full_size", False) else None
    profile = _profile(9, 576, 324)
    settings = SynthesisSettings(views=9, **options)
    quilt = gpu.render(frame, profile, settings, panel=False, atlas=True, layout=layout)
    assert quilt.atlas is not None
    gpu.render(frame, profile, settings, layout=quilt.layout)
    assert gpu._atlas_storage is not None and gpu._atlas_storage.side_by_side
    expected = side_by_side(split(quilt.atlas, quilt.layout))
    np.testing.assert_array_equal(_stored_side_by_side(gpu, 8), expected)


@pytest.mark.parametrize("method", STORING_SIDE_BY_SIDE)
@pytest.mark.parametrize(
    "lens",
    [{}, {"blend": "linear"}, {"mirror_x": True}],
    ids=["nearest", "linear", "mirrored"],
)
def test_the_side_by_side_atlas_weaves_as_its_quilt_does(
    gpu: Renderer, method: str, lens: dict
) -> None:
    """Woven from the side-by-side views, and from the quilt read back and loaded (as
    --from-quilt and a render asking for the atlas weave it): the same panel, bit for bit
    (weave.frag filters both storages by the same arithmetic)."""
    profile = _profile(25, **lens)
    frame = _frame(1920, 1080)
    settings = SynthesisSettings(views=25, method=method)  # type: ignore[arg-type]
    woven = gpu.render(frame, profile, settings)
    assert gpu._atlas_storage is not None and gpu._atlas_storage.side_by_side
    quilt = gpu.read("atlas")
    gpu.load_atlas(quilt, woven.layout)
    gpu.weave(profile, woven.layout)
    assert woven.panel is not None
    np.testing.assert_array_equal(gpu.read("panel"), woven.panel)
    with_atlas = gpu.render(frame, profile, settings, atlas=True)
    assert with_atlas.panel is not None
    np.testing.assert_array_equal(with_atlas.panel, woven.panel)


@pytest.mark.parametrize("method", STORING_SIDE_BY_SIDE)
def test_unused_quilt_tiles_read_back_black(gpu: Renderer, method: str) -> None:
    """7 views in a 3x3 quilt: two black tiles, whether drawn as the quilt or read back
    from side-by-side views (the quilt texture drawn full beforehand, so that what the
    read leaves alone would show)."""
    frame = Frame(*make_scene("smooth", 64, 36).frame())
    profile = _profile(7, 192, 108)
    full = AtlasLayout(3, 3, 64, 36, 9, 16 / 9)
    layout = AtlasLayout(3, 3, 64, 36, 7, 16 / 9)
    for as_quilt in (True, False):
        gpu.render(
            frame, _profile(9, 192, 108), SynthesisSettings(views=9), atlas=True, layout=full
        )
        settings = SynthesisSettings(views=7, method=method)  # type: ignore[arg-type]
        gpu.render(frame, profile, settings, atlas=as_quilt, layout=layout)
        assert gpu._atlas_storage is not None and gpu._atlas_storage.side_by_side != as_quilt
        atlas = gpu.read("atlas")
        for view in range(9):
            x0, y0 = layout.tile_origin(view)
            drawn = atlas[y0 : y0 + 36, x0 : x0 + 64].any()
            assert drawn == (view < 7), (as_quilt, view)


def test_panel_and_atlas_renders_in_turn_keep_their_textures(gpu: Renderer) -> None:
    """An HTTP worker serving panels and atlases in turn: each storage keeps its texture."""
    frame = _frame(192, 108)
    profile = _profile(9, 192, 108)
    settings = SynthesisSettings(views=9)
    gpu.render(frame, profile, settings)
    gpu.render(frame, profile, settings, panel=False, atlas=True)
    textures = {name: gpu._textures[name].glo for name in ("atlas", "atlas_side_by_side")}
    for _ in range(2):
        gpu.render(frame, profile, settings)
        gpu.render(frame, profile, settings, panel=False, atlas=True)
    assert {name: gpu._textures[name].glo for name in textures} == textures


def test_a_side_by_side_atlas_weaves_with_its_own_layout_only(gpu: Renderer) -> None:
    from renderer.errors import InputError

    frame = _frame(192, 108)
    profile = _profile(9, 192, 108)
    gpu.render(frame, profile, SynthesisSettings(views=9))
    other = AtlasLayout(9, 1, 21, 108, 9, 192 / 108)  # 189x108: not even the same size
    same_size = AtlasLayout(1, 9, 192, 12, 9, 16.0)  # 192x108 pixels, another quilt
    with pytest.raises(InputError, match="the layout is 189x108 pixels"):
        gpu.weave(profile, other)
    with pytest.raises(InputError, match="side by side per pixel; the layout is 1x9"):
        gpu.weave(profile, same_size)
