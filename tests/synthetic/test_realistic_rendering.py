"""Shading, camera effects and capture rigs of the realistic generator, against hand-computed values.

Oracles: the Blinn–Phong formula of the shading module's docstring evaluated here from the rays
``K^-1 (u, v, 1)``; the camera-effect formulas of the photometric docstring; ray/plane depth solved by hand;
the rig geometry stated in the capture-rig docstring (look-at, baselines, identities).
"""

from __future__ import annotations

import math

import pytest
import torch

from mvsblocks.synthetic import (
    RIG_KINDS,
    CameraEffects,
    ConstantTexture,
    Lighting,
    Material,
    Plane,
    RasterTexture,
    ShadowBand,
    apply_camera_effects,
    capture_rig,
    cast_views,
    horizontal_rig,
    pinhole_intrinsics,
    random_camera_effects,
    shade_view,
    shadow_factor,
)

pytestmark = pytest.mark.usefixtures("one_thread")

H, W = 33, 49  # odd: the principal point ((W-1)/2, (H-1)/2) = (24, 16) is a pixel centre
FOCAL = 40.0
EYE4 = torch.eye(4, dtype=torch.float64)


def _gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _pixel_rays(K: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Camera-frame rays ``K^-1 (u, v, 1)`` ``(H, W, 3)`` float64, written out from the pinhole model."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=torch.float64), torch.arange(width, dtype=torch.float64), indexing="ij"
    )
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    return torch.stack([(u - cx) / fx, (v - cy) / fy, torch.ones_like(u)], dim=-1)


def _centre(E: torch.Tensor) -> torch.Tensor:
    """Camera centre ``-R^T t`` of a world→camera matrix."""
    return -E[:3, :3].T @ E[:3, 3]


def _unit(vector) -> torch.Tensor:
    vector = torch.as_tensor(vector, dtype=torch.float64)
    return vector / vector.norm()


# ---------------------------------------------------------------------------------- exact plane depth


def _strong_effects() -> CameraEffects:
    return CameraEffects(
        exposure=1.4,
        white_balance=(0.8, 1.0, 1.25),
        vignetting=0.6,
        blur=1.5,
        shot_noise=0.02,
        read_noise=0.05,
        gamma=2.2,
        jpeg_quality=20,
    )


@pytest.mark.parametrize("kind", RIG_KINDS)
def test_plane_depth_is_exact_under_every_effect(kind):
    Z = 800.0
    height, width = 32, 48
    spread = 12.0 if kind in ("arc", "orbit") else 0.15
    K, E = capture_rig(kind, 3, height, width, FOCAL, Z, spread, _gen(1))
    texture = RasterTexture(torch.rand(3, 32, 32, generator=_gen(2)), origin=(0.0, 0.0, Z), texel=Z / FOCAL * 0.7)
    plane = Plane((0.0, 0.0, Z), (0.0, 0.0, -1.0), texture)
    lighting = Lighting(
        direction=(0.2, -0.4, -1.0),
        ambient=0.3,
        shadows=(ShadowBand((0.0, 0.0, Z), radius=60.0, softness=10.0, strength=0.7),),
    )
    views = cast_views([plane], K, E, height, width)
    rays = _pixel_rays(K[0], height, width).reshape(-1, 3)
    for i, view in enumerate(views):
        depth = view.hits.depth
        assert bool(torch.isfinite(depth).all()) and bool((view.hits.index == 0).all())
        if kind == "stereo":  # rectified: a fronto-parallel plane has depth Z at every pixel of every view
            assert bool((depth == Z).all())
        # ray/plane by hand: world ray C + t R^T K^-1 (u, v, 1); the plane z = Z gives t = (Z - C_z) / d_z
        R, C = E[i, :3, :3], _centre(E[i])
        directions = rays @ R  # rows R^T r
        torch.testing.assert_close(depth, (Z - C[2]) / directions[:, 2], rtol=1e-12, atol=0)
        # and the back-projected depth E^-1 [z K^-1 (u, v, 1), 1] lies on the plane
        cam = torch.cat([depth[:, None] * rays, torch.ones_like(depth)[:, None]], dim=-1)
        world = cam @ torch.linalg.inv(E[i]).T
        torch.testing.assert_close(world[:, 2], torch.full_like(depth, Z), rtol=1e-12, atol=0)
        radiance = shade_view([plane], [Material(0.8, 16.0)], view, lighting)
        assert bool(torch.isfinite(radiance).all()) and float(radiance.min()) >= 0.0
        image = apply_camera_effects(radiance, _strong_effects(), _gen(10 + i))
        assert image.shape == (3, height, width) and image.dtype == torch.float32
        assert bool(torch.isfinite(image).all()) and float(image.min()) >= 0.0 and float(image.max()) <= 1.0
        assert float(image.std()) > 0.01  # something was drawn


# -------------------------------------------------------------------------------------------- shading


def _blinn_phong(
    K, E, height, width, Z, albedo, light, ambient, colour, k_s, shininess, shadow_fn=None
) -> torch.Tensor:
    """The shading docstring's formula for the fronto-parallel plane z = Z, every pixel, ``(3, H, W)``."""
    rays = _pixel_rays(K, height, width).reshape(-1, 3)
    R, C = E[:3, :3], _centre(E)
    d = rays @ R  # world directions
    t = (Z - C[2]) / d[:, 2]
    points = C + t[:, None] * d
    n = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64)  # faces every camera on the -z side
    l_dir = _unit(light)
    view = -d / d.norm(dim=-1, keepdim=True)
    half = (l_dir + view) / (l_dir + view).norm(dim=-1, keepdim=True)
    s = torch.ones(points.shape[0], dtype=torch.float64) if shadow_fn is None else shadow_fn(points)
    n_l = float(n @ l_dir)
    diffuse = ambient + (1 - ambient) * s * max(0.0, n_l)
    highlight = k_s * s * (half @ n).clamp_min(0.0) ** shininess
    albedo = torch.as_tensor(albedo, dtype=torch.float64)
    colour = torch.as_tensor(colour, dtype=torch.float64)
    rgb = (albedo[None, :] * diffuse[:, None] + highlight[:, None]) * colour[None, :]
    return rgb.T.reshape(3, height, width)


def _shade(texture, material, lighting, K, E, Z=300.0):
    plane = Plane((0.0, 0.0, Z), (0.0, 0.0, -1.0), texture)
    view = cast_views([plane], K[None], E[None], H, W)[0]
    return shade_view([plane], [material], view, lighting)


def _band_factor(points: torch.Tensor, light, point, radius: float, softness: float, strength: float) -> torch.Tensor:
    """One shadow band written out: ``1 - strength * sigmoid((radius - dist) / softness)``, dist to its axis."""
    l_dir = _unit(light)
    offset = points - torch.as_tensor(point, dtype=torch.float64)
    across = offset - (offset @ l_dir)[:, None] * l_dir
    return 1 - strength * torch.sigmoid((radius - across.norm(dim=-1)) / softness)


@pytest.mark.parametrize("constant_raster", [False, True])
def test_blinn_phong_on_a_plane_matches_the_docstring_formula(constant_raster):
    K, E, Z = pinhole_intrinsics(H, W, FOCAL), EYE4, 300.0
    albedo = (0.6, 0.5, 0.4)
    texture = (
        RasterTexture(torch.tensor(albedo)[:, None, None].expand(3, 16, 16).clone(), origin=(0.0, 0.0, Z))
        if constant_raster
        else ConstantTexture(albedo)
    )
    light, ambient, colour = (0.1, -0.1, -1.0), 0.3, (1.0, 0.9, 0.8)
    band = (30.0, 10.0, Z), 25.0, 6.0, 0.5
    lighting = Lighting(direction=light, ambient=ambient, colour=colour, shadows=(ShadowBand(*band),))

    def one_band(points):
        return _band_factor(points, light, *band)

    out = _shade(texture, Material(0.5, 20.0), lighting, K, E, Z)
    expected = _blinn_phong(K, E, H, W, Z, albedo, light, ambient, colour, 0.5, 20.0, one_band)
    torch.testing.assert_close(out.double(), expected, rtol=0, atol=2e-6)
    # unshadowed, the highlight peaks where h = n: the light's mirror direction, pixel (cx + f lx/-lz, cy + f ly/-lz)
    unshadowed = Lighting(direction=light, ambient=ambient, colour=colour)
    glossy = _shade(texture, Material(0.5, 20.0), unshadowed, K, E, Z)
    matte = _shade(texture, Material(0.0), unshadowed, K, E, Z)
    assert divmod(int((glossy - matte).sum(0).argmax()), W) == (16 - 4, 24 + 4)
    # a few pixels written out with scalars: the centre, two corners and the peak
    l_dir = _unit(light)
    for v, u in [(16, 24), (0, 0), (32, 48), (12, 28)]:
        d = torch.tensor([(u - 24) / FOCAL, (v - 16) / FOCAL, 1.0], dtype=torch.float64)
        view = -d / d.norm()
        h = (l_dir + view) / (l_dir + view).norm()
        s = float(one_band((Z * d)[None])[0])
        n_l, n_h = -float(l_dir[2]), -float(h[2])  # n = (0, 0, -1)
        for c in range(3):
            value = (albedo[c] * (ambient + (1 - ambient) * s * n_l) + 0.5 * s * max(n_h, 0.0) ** 20.0) * colour[c]
            assert float(out[c, v, u]) == pytest.approx(value, abs=2e-6)


def test_light_behind_the_surface_leaves_only_ambient():
    # n.l < 0: no diffuse term and no highlight (the highlight is gated on n.l > 0)
    K, E = pinhole_intrinsics(H, W, FOCAL), EYE4
    albedo = (0.6, 0.5, 0.4)
    lighting = Lighting(direction=(0.1, -0.1, 1.0), ambient=0.3)
    out = _shade(ConstantTexture(albedo), Material(0.9, 4.0), lighting, K, E)
    expected = (0.3 * torch.tensor(albedo))[:, None, None].expand(3, H, W)
    torch.testing.assert_close(out, expected, rtol=0, atol=1e-6)


def test_highlight_moves_with_the_viewpoint_and_matte_colours_do_not():
    # two rectified cameras b apart see the plane point of reference pixel (u, v) at (u - f b / Z, v)
    Z, b = 300.0, 75.0
    shift = int(FOCAL * b / Z)  # 10 pixels
    K, E = horizontal_rig(2, H, W, FOCAL, b)
    texture = RasterTexture(torch.rand(3, 16, 16, generator=_gen(0)), origin=(0.0, 0.0, Z), texel=3.0)
    light = (0.1, -0.1, -1.0)
    band = (20.0, 0.0, Z), 30.0, 8.0, 0.6
    lighting = Lighting(direction=light, ambient=0.3, shadows=(ShadowBand(*band),))

    def one_band(points):
        return _band_factor(points, light, *band)

    plane = Plane((0.0, 0.0, Z), (0.0, 0.0, -1.0), texture)
    views = cast_views([plane], K, E, H, W)
    matte = [shade_view([plane], [Material(0.0)], view, lighting) for view in views]
    glossy = [shade_view([plane], [Material(0.8, 30.0)], view, lighting) for view in views]
    # same surface point: matte colours agree across the views, glossy ones do not
    torch.testing.assert_close(matte[0][:, :, shift:], matte[1][:, :, :-shift], rtol=0, atol=1e-5)
    specular = [g - m for g, m in zip(glossy, matte)]
    difference = (specular[0][:, :, shift:] - specular[1][:, :, :-shift]).abs()
    assert float(difference.max()) > 0.1
    # each view's highlight is the formula with that view's direction to the camera
    black = (0.0, 0.0, 0.0)
    for i, term in enumerate(specular):
        expected = _blinn_phong(K[i], E[i], H, W, Z, black, light, 0.0, (1.0, 1.0, 1.0), 0.8, 30.0, one_band)
        torch.testing.assert_close(term.double(), expected, rtol=0, atol=1e-5)


def test_shadow_factor_of_one_band_at_hand_picked_points():
    light = _unit((0.3, -0.6, -1.0))
    p = torch.tensor([10.0, -20.0, 500.0], dtype=torch.float64)
    r, soft, k = 40.0, 5.0, 0.6
    lighting = Lighting(direction=light, shadows=(ShadowBand(p, r, soft, k),))
    across = _unit(torch.linalg.cross(light, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)))
    cases = [
        (p, 1 - k / (1 + math.exp(-r / soft))),  # on the axis
        (p + 250.0 * light, 1 - k / (1 + math.exp(-r / soft))),  # along the axis: the same
        (p + r * across, 1 - k * 0.5),  # on the cylinder
        (p + (r + 2 * soft) * across - 70.0 * light, 1 - k / (1 + math.exp(2.0))),  # in the penumbra
        (p + (r - 3 * soft) * across, 1 - k / (1 + math.exp(-3.0))),
        (p + 1e4 * across, 1.0),  # far away: lit
    ]
    points = torch.stack([point for point, _ in cases])
    expected = torch.tensor([value for _, value in cases], dtype=torch.float64)
    torch.testing.assert_close(shadow_factor(points, lighting), expected, rtol=0, atol=1e-12)
    # two bands multiply; no band is a factor of 1
    second = ShadowBand(p + 30.0 * across, 20.0, 4.0, 0.3)
    both = shadow_factor(points, Lighting(direction=light, shadows=(lighting.shadows[0], second)))
    alone = shadow_factor(points, Lighting(direction=light, shadows=(second,)))
    torch.testing.assert_close(both, expected * alone, rtol=0, atol=1e-12)
    assert torch.equal(shadow_factor(points, Lighting(direction=light)), torch.ones(len(cases), dtype=torch.float64))


@pytest.mark.parametrize(
    ("factory", "name"),
    [
        (lambda: Material(specular=-0.1), "specular"),
        (lambda: Material(shininess=0.0), "shininess"),
        (lambda: ShadowBand((0, 0, 0), radius=0.0, softness=1.0), "radius"),
        (lambda: ShadowBand((0, 0, 0), radius=1.0, softness=-1.0), "softness"),
        (lambda: ShadowBand((0, 0, 0), radius=1.0, softness=1.0, strength=1.5), "strength"),
        (lambda: Lighting(direction=(0, 0, 0)), "direction"),
        (lambda: Lighting(ambient=1.2), "ambient"),
        (lambda: Lighting(colour=(1.0, -0.1, 1.0)), "colour"),
    ],
)
def test_shading_parameters_are_validated(factory, name):
    with pytest.raises(ValueError, match=name):
        factory()


def test_shade_view_needs_one_material_per_primitive():
    K, E = pinhole_intrinsics(8, 8, 10.0)[None], EYE4[None]
    plane = Plane((0.0, 0.0, 100.0), (0.0, 0.0, -1.0))
    view = cast_views([plane], K, E, 8, 8)[0]
    with pytest.raises(ValueError, match="materials"):
        shade_view([plane], [], view, Lighting())


# --------------------------------------------------------------------------------------- camera effects


def test_identity_effects_leave_the_image_unchanged():
    image = torch.rand(3, H, W, generator=_gen(0))
    gen = _gen(5)
    out = apply_camera_effects(image, CameraEffects(), gen)
    assert torch.equal(out, image)
    assert torch.equal(gen.get_state(), _gen(5).get_state())  # and draws no noise


def test_exposure_and_white_balance_scale_linearly():
    image = 0.5 * torch.rand(3, H, W, generator=_gen(1))
    gains = torch.tensor([0.9, 1.0, 1.2])
    out = apply_camera_effects(image, CameraEffects(exposure=1.6, white_balance=(0.9, 1.0, 1.2)), _gen(0))
    torch.testing.assert_close(out, image * 1.6 * gains[:, None, None], rtol=1e-6, atol=1e-7)
    torch.testing.assert_close(out.mean(dim=(1, 2)), image.mean(dim=(1, 2)) * 1.6 * gains, rtol=1e-5, atol=0)
    # a gain that overshoots clips at 1
    assert float(apply_camera_effects(torch.full((3, 4, 4), 0.8), CameraEffects(exposure=2.0), _gen(0)).max()) == 1.0


def test_vignetting_darkens_the_corners_by_the_formula():
    strength, value = 0.4, 0.8
    out = apply_camera_effects(torch.full((3, H, W), value), CameraEffects(vignetting=strength), _gen(0))
    assert torch.equal(out[:, 16, 24], torch.full((3,), value))  # the centre pixel
    half_diagonal2 = (H / 2) ** 2 + (W / 2) ** 2
    for v, u in [(0, 0), (0, W - 1), (H - 1, 0), (H - 1, W - 1), (5, 30)]:
        r2 = ((u - 24) ** 2 + (v - 16) ** 2) / half_diagonal2
        expected = value * (1 - strength * r2)
        torch.testing.assert_close(out[:, v, u], torch.full((3,), expected), rtol=1e-6, atol=1e-7)
    corner = float(out[0, 0, 0])
    assert corner < value * 0.7 and float(out[0].min()) == pytest.approx(corner)


def test_blur_keeps_flat_images_and_smooths_texture():
    flat = torch.full((3, H, W), 0.35)
    torch.testing.assert_close(apply_camera_effects(flat, CameraEffects(blur=2.0), _gen(0)), flat)
    noise = torch.rand(3, H, W, generator=_gen(2))
    blurred = apply_camera_effects(noise, CameraEffects(blur=1.5), _gen(0))
    assert float(blurred.std()) < 0.5 * float(noise.std())
    assert float(blurred.mean()) == pytest.approx(float(noise.mean()), abs=0.01)


def test_noise_is_reproducible_and_has_the_documented_variance():
    shot, read = 0.01, 0.05
    effects = CameraEffects(shot_noise=shot, read_noise=read)
    levels = (0.25, 0.55)
    image = torch.empty(3, 64, 96)
    image[:, :, :48], image[:, :, 48:] = levels
    first = apply_camera_effects(image, effects, _gen(3))
    assert torch.equal(first, apply_camera_effects(image, effects, _gen(3)))
    assert not torch.equal(first, apply_camera_effects(image, effects, _gen(4)))
    # x + N(0, shot x + read^2): 9216 samples per level, clipping at 0 and 1 is > 3.5 sigma away (rare)
    for half, x in zip((first[:, :, :48], first[:, :, 48:]), levels):
        residual = (half - x).double()
        assert float(residual.mean()) == pytest.approx(0.0, abs=0.01)
        assert float(residual.var()) == pytest.approx(shot * x + read**2, rel=0.1)


def test_gamma_applies_the_inverse_power():
    image = torch.rand(3, H, W, generator=_gen(6))
    out = apply_camera_effects(image, CameraEffects(gamma=2.2), _gen(0))
    torch.testing.assert_close(out, image.pow(1 / 2.2), rtol=1e-6, atol=1e-7)


def test_jpeg_at_quality_100_stays_close_and_low_quality_does_not():
    v, u = torch.meshgrid(torch.linspace(0, 1, 64), torch.linspace(0, 1, 96), indexing="ij")
    smooth = torch.stack([0.2 + 0.6 * u, 0.2 + 0.6 * v, 0.5 + 0.3 * u * v])
    best = apply_camera_effects(smooth, CameraEffects(jpeg_quality=100), _gen(0))
    worst = apply_camera_effects(smooth, CameraEffects(jpeg_quality=5), _gen(0))
    assert float((best - smooth).abs().mean()) < 2e-3 and float((best - smooth).abs().max()) < 0.03
    assert float((worst - smooth).abs().mean()) > 5 * float((best - smooth).abs().mean())
    assert best.shape == smooth.shape and float(best.min()) >= 0.0 and float(best.max()) <= 1.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"exposure": 0.0}, "exposure"),
        ({"exposure": -1.0}, "exposure"),
        ({"exposure": float("nan")}, "exposure"),
        ({"white_balance": (1.0, 1.0)}, "white_balance"),
        ({"white_balance": (1.0, 0.0, 1.0)}, "white_balance"),
        ({"vignetting": 1.0}, "vignetting"),
        ({"vignetting": -0.1}, "vignetting"),
        ({"blur": -0.5}, "blur"),
        ({"shot_noise": -0.01}, "shot_noise"),
        ({"read_noise": -0.01}, "read_noise"),
        ({"gamma": 0.0}, "gamma"),
        ({"jpeg_quality": 0}, "jpeg_quality"),
        ({"jpeg_quality": 101}, "jpeg_quality"),
        ({"jpeg_quality": 50.0}, "jpeg_quality"),
    ],
)
def test_camera_effects_reject_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        CameraEffects(**kwargs)


def test_apply_camera_effects_checks_the_radiance_shape():
    with pytest.raises(ValueError, match="radiance"):
        apply_camera_effects(torch.rand(4, 8, 8), CameraEffects(), _gen(0))


@pytest.mark.parametrize(("low_light", "noisy"), [(False, False), (True, False), (False, True)])
def test_random_camera_effects_are_deterministic_and_in_the_documented_ranges(low_light, noisy):
    draws = [random_camera_effects(_gen(s), low_light=low_light, noisy=noisy) for s in range(40)]
    assert draws[0] == random_camera_effects(_gen(0), low_light=low_light, noisy=noisy)
    assert len({d.exposure for d in draws}) == len(draws)
    for effects in draws:
        assert (0.15 <= effects.exposure <= 0.35) if low_light else (0.75 <= effects.exposure <= 1.3)
        assert all(0.92 <= g <= 1.08 for g in effects.white_balance)
        assert 0.0 <= effects.vignetting <= 0.35 and 0.9 <= effects.gamma <= 1.15
        if noisy:
            assert effects.jpeg_quality is not None and 25 <= effects.jpeg_quality <= 60
            assert effects.read_noise >= 0.02 and effects.shot_noise >= 0.004
        elif effects.jpeg_quality is not None:
            assert 60 <= effects.jpeg_quality <= 95
    if not noisy:
        assert any(d.jpeg_quality is None for d in draws) and any(d.jpeg_quality is not None for d in draws)


# ------------------------------------------------------------------------------------------------ rigs

TARGET_DISTANCE = 1000.0


def _rig(kind: str, num_views: int, spread: float, seed: int = 0):
    return capture_rig(kind, num_views, 32, 48, FOCAL, TARGET_DISTANCE, spread, _gen(seed))


@pytest.mark.parametrize("kind", RIG_KINDS)
@pytest.mark.parametrize("num_views", [2, 3, 5])
def test_every_rig_has_the_reference_at_the_identity(kind, num_views):
    for seed in range(3):
        K, E = _rig(kind, num_views, 10.0 if kind in ("arc", "orbit") else 0.1, seed)
        assert K.shape == (num_views, 3, 3) and E.shape == (num_views, 4, 4) and E.dtype == torch.float64
        assert torch.equal(E[0], EYE4)
        assert torch.equal(K, pinhole_intrinsics(32, 48, FOCAL).expand(num_views, 3, 3))
        for extrinsic in E:  # proper rigid motions
            R = extrinsic[:3, :3]
            torch.testing.assert_close(R.T @ R, torch.eye(3, dtype=torch.float64), rtol=0, atol=1e-12)
            assert float(torch.linalg.det(R)) == pytest.approx(1.0, abs=1e-12)
            assert torch.equal(extrinsic[3], EYE4[3])


@pytest.mark.parametrize("num_views", [2, 4])
def test_stereo_rig_is_rectified_with_the_documented_baseline(num_views):
    spread = 0.08
    _, E = _rig("stereo", num_views, spread)
    baseline = spread * TARGET_DISTANCE
    for i in range(num_views):
        assert torch.equal(E[i, :3, :3], torch.eye(3, dtype=torch.float64))
        torch.testing.assert_close(
            _centre(E[i]), torch.tensor([i * baseline, 0.0, 0.0], dtype=torch.float64), rtol=0, atol=1e-9
        )


def _project(K: torch.Tensor, E: torch.Tensor, point: torch.Tensor) -> tuple[torch.Tensor, float]:
    cam = E[:3, :3] @ point + E[:3, 3]
    pixel = K @ cam
    return pixel[:2] / pixel[2], float(cam[2])


@pytest.mark.parametrize("kind", ["arc", "orbit"])
@pytest.mark.parametrize("num_views", [2, 3, 5])
def test_arc_and_orbit_cameras_look_at_the_target(kind, num_views):
    target = torch.tensor([0.0, 0.0, TARGET_DISTANCE], dtype=torch.float64)
    for seed in range(3):
        K, E = _rig(kind, num_views, 15.0, seed)
        for i in range(num_views):
            pixel, depth = _project(K[i], E[i], target)
            torch.testing.assert_close(pixel, torch.tensor([23.5, 15.5], dtype=torch.float64), rtol=0, atol=1e-9)
            assert depth > 0


def test_arc_angles_lie_in_the_documented_cap():
    # the arc draws polar angles about the target in [0.35 spread, spread], at the target distance
    target = torch.tensor([0.0, 0.0, TARGET_DISTANCE], dtype=torch.float64)
    spread = 18.0
    for seed in range(4):
        _, E = _rig("arc", 5, spread, seed)
        reference = _centre(E[0]) - target
        for i in range(1, 5):
            offset = _centre(E[i]) - target
            assert float(offset.norm()) == pytest.approx(TARGET_DISTANCE, rel=1e-9)
            angle = math.degrees(math.acos(float(offset @ reference / (offset.norm() * reference.norm()))))
            assert 0.35 * spread - 1e-6 <= angle <= spread + 1e-6


@pytest.mark.parametrize("num_views", [2, 3, 4, 5, 6])
def test_orbit_turns_by_at_most_spread_about_the_target(num_views):
    # `spread` is the orbit's largest angle (capture_rigs docstring); its turntable (yaw) angle about the target
    target = torch.tensor([0.0, 0.0, TARGET_DISTANCE], dtype=torch.float64)
    spread = 12.0
    _, E = _rig("orbit", num_views, spread)
    angles = []  # the angle at the target between the reference and each camera (the circle may be tilted)
    reference = torch.nn.functional.normalize(_centre(E[0]) - target, dim=0)
    for i in range(1, num_views):
        offset = _centre(E[i]) - target
        assert float(offset.norm()) == pytest.approx(TARGET_DISTANCE, rel=1e-9)  # on the circle
        cos = float(torch.nn.functional.normalize(offset, dim=0) @ reference)
        angles.append(math.degrees(math.acos(min(1.0, cos))))
    assert max(angles) == pytest.approx(spread, abs=1e-6), angles


def test_line_rig_spreads_along_x_and_forward_rig_moves_along_z():
    spread = 0.2
    reach = spread * TARGET_DISTANCE
    for seed in range(4):
        _, E = _rig("line", 5, spread, seed)
        centres = torch.stack([_centre(e) for e in E])
        assert float(centres[:, 2].abs().max()) < 1e-9
        assert float(centres[:, 1].abs().max()) <= 0.1 * reach + 1e-9
        assert float(centres[:, 0].abs().max()) == pytest.approx(reach, rel=1e-9)
        _, E = _rig("forward", 5, spread, seed)
        centres = torch.stack([_centre(e) for e in E])[1:]
        assert bool((centres[:, 2].abs() > 0).all())
        assert bool((centres[:, :2].abs() <= 0.2 * centres[:, 2:].abs() + 1e-9).all())  # mostly along z
        assert float(centres[:, 2].max()) > 0 > float(centres[:, 2].min())  # forward and backward
        assert float(centres[:, 2].abs().max()) == pytest.approx(reach, rel=1e-9)
        for extrinsic in E[1:]:  # small rotations only (< 2 degrees)
            cos = (float(torch.trace(extrinsic[:3, :3])) - 1) / 2
            assert math.degrees(math.acos(min(1.0, cos))) <= 2.0 + 1e-6


def test_rigs_are_deterministic_in_the_generator():
    for kind in RIG_KINDS:
        spread = 10.0 if kind in ("arc", "orbit") else 0.1
        first, again = _rig(kind, 4, spread, 7), _rig(kind, 4, spread, 7)
        assert torch.equal(first[0], again[0]) and torch.equal(first[1], again[1])
        if kind != "stereo":  # the stereo rig is fixed by its arguments
            assert not torch.equal(first[1], _rig(kind, 4, spread, 8)[1])


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("spiral", 3, FOCAL, 1000.0, 0.1), "kind"),
        (("arc", 1, FOCAL, 1000.0, 10.0), "num_views"),
        (("stereo", 0, FOCAL, 1000.0, 0.1), "num_views"),
        (("line", 2.0, FOCAL, 1000.0, 0.1), "num_views"),
        (("stereo", 2, 0.0, 1000.0, 0.1), "focal"),
        (("stereo", 2, FOCAL, 0.0, 0.1), "distance"),
        (("arc", 2, FOCAL, -5.0, 10.0), "distance"),
        (("orbit", 3, FOCAL, 1000.0, 0.0), "spread"),
        (("forward", 3, FOCAL, 1000.0, -0.1), "spread"),
    ],
)
def test_capture_rig_rejects_bad_arguments(args, match):
    kind, views, focal, distance, spread = args
    with pytest.raises(ValueError, match=match):
        capture_rig(kind, views, 32, 48, focal, distance, spread, _gen(0))
