"""Colour maps (issue 6 §2-3) are pure numpy: exact display values at known inputs, symmetric
ranges, non-finite inputs flagged, and importable without bpy."""
import subprocess
import sys

import numpy as np
import pytest

from blender import colormaps as cm


def hx(code):
    return np.array([int(code[i:i + 2], 16) / 255 for i in (0, 2, 4)])


def test_imports_without_bpy():
    code = ("import sys, blender, blender.colormaps, blender.report, ui.overlay_math;"
            "print('bpy' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def test_diverging_exact_anchors_and_clipping():
    x = np.array([-3.0, -2.0, -1.0, -0.5, 0.0, 1.0, 2.0, 10.0])
    rgb = cm.diverging(x, 2.0)
    np.testing.assert_allclose(rgb[0], hx("2166ac"))            # clipped at -vmax
    np.testing.assert_allclose(rgb[1], hx("2166ac"))
    np.testing.assert_allclose(rgb[2], hx("92c5de"))            # t = -0.5
    np.testing.assert_allclose(rgb[3], (hx("92c5de") + hx("f7f7f7")) / 2)   # t = -0.25
    np.testing.assert_allclose(rgb[4], hx("f7f7f7"))            # zero
    np.testing.assert_allclose(rgb[5], hx("f4a582"))
    np.testing.assert_allclose(rgb[6], hx("b2182b"))
    np.testing.assert_allclose(rgb[7], hx("b2182b"))
    # zero range: everything is the zero colour (an exactly zero gradient is neutral)
    np.testing.assert_allclose(cm.diverging(np.array([1.0, -5.0]), 0.0), [hx("f7f7f7")] * 2)


def test_sequential_exact_anchors():
    rgb = cm.sequential(np.array([-1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 9.0]), 4.0)
    want = [hx("440154"), hx("440154"), hx("3b528b"), hx("21918c"), hx("5ec962"), hx("fde725"),
            hx("fde725")]
    np.testing.assert_allclose(rgb, want)


def test_flow_wheel_directions_on_screen():
    # channel 1 points *down* the image (rows); on screen "up" is -row
    f = np.array([[1.0, 0.0], [0.0, -1.0], [-1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.5, 0.0], [7.0, 0.0]])
    rgb = cm.flow_wheel(f, 1.0)
    np.testing.assert_allclose(rgb[0], [1.0, 0.0, 0.0], atol=1e-12)   # right: red
    np.testing.assert_allclose(rgb[1], [0.5, 1.0, 0.0], atol=1e-12)   # up: 90°
    np.testing.assert_allclose(rgb[2], [0.0, 1.0, 1.0], atol=1e-12)   # left: cyan
    np.testing.assert_allclose(rgb[3], [0.5, 0.0, 1.0], atol=1e-12)   # down: 270°
    np.testing.assert_allclose(rgb[4], [1.0, 1.0, 1.0], atol=1e-12)   # still: white
    np.testing.assert_allclose(rgb[5], [1.0, 0.5, 0.5], atol=1e-12)   # half speed: half saturation
    np.testing.assert_allclose(rgb[6], [1.0, 0.0, 0.0], atol=1e-12)   # clipped


def test_luminance_srgb_and_percentile():
    np.testing.assert_allclose(cm.luminance(np.array([[[1.0, 1.0, 1.0], [1.0, 0.0, 0.0]]])), [[1.0, 0.2126]])
    np.testing.assert_allclose(cm.srgb_encode(np.array([0.0, 0.002, 0.5, 1.0, 2.0])),
                               [0.0, 0.02584, 1.055 * 0.5 ** (1 / 2.4) - 0.055, 1.0, 1.0], rtol=1e-12)
    a = np.concatenate([np.arange(101.0), [np.nan, np.inf]])
    assert cm.robust_max(-a) == pytest.approx(99.0)              # |value|, non-finite ignored
    assert cm.robust_max(np.array([np.nan])) == 0.0


def test_auto_modes_per_pass():
    assert cm.auto_mode("grad_fd") == "DIVERGING"
    assert cm.auto_mode("grad_interior") == "DIVERGING"
    assert cm.auto_mode("divergence_gv") == "DIVERGING"
    assert cm.auto_mode("flow") == "FLOW"
    assert cm.auto_mode("velocity_world") == "SEQUENTIAL"
    assert cm.auto_mode("radiance") == "SEQUENTIAL"
    assert cm.auto_mode("something", np.array([-1.0])) == "DIVERGING"


def test_colorize_gradient_symmetric_range_and_bad_pixels():
    g = np.zeros((2, 101, 3))
    g[0, :, :] = np.linspace(-1.0, 1.0, 101)[:, None] * np.array([1.0, 1.0, 1.0])
    g[1, :, :] = 0.0
    g[1, 0, 1] = np.nan
    m = cm.colorize("grad_fd", g)
    assert m.mode == "DIVERGING" and m.vmin == -m.vmax
    ref = cm.robust_max(cm.luminance(g)[np.isfinite(cm.luminance(g))])
    assert m.vmax == pytest.approx(ref)
    assert m.n_bad == 1
    np.testing.assert_allclose(m.rgb[1, 0], cm.BAD_COLOR)
    np.testing.assert_allclose(m.rgb[1, 1], hx("f7f7f7"), atol=1e-7)
    np.testing.assert_allclose(m.rgb[0, 100], hx("b2182b"), atol=1e-7)   # above the 99th pct: clipped
    assert m.rgb.dtype == np.float32 and np.all(np.isfinite(m.rgb))
    # manual range
    m2 = cm.colorize("grad_fd", g, vmax=4.0)
    assert (m2.vmin, m2.vmax) == (-4.0, 4.0)
    np.testing.assert_allclose(m2.rgb[0, 100], (hx("f7f7f7") + hx("f4a582")) / 2, atol=1e-6)   # 1/4 → t=0.25


def test_colorize_velocity_magnitude_and_flow():
    v = np.zeros((1, 3, 3))
    v[0, 1] = (3.0, 4.0, 0.0)           # |v| = 5
    v[0, 2] = (0.0, 0.0, 10.0)          # |v| = 10
    m = cm.colorize("velocity_world", v, vmax=10.0)
    assert m.mode == "SEQUENTIAL" and m.label == "|v|"
    np.testing.assert_allclose(m.rgb[0], [hx("440154"), hx("21918c"), hx("fde725")], atol=1e-6)
    f = np.zeros((1, 2, 3))
    f[0, 0, :2] = (2.0, 0.0)
    m = cm.colorize("flow", f, vmax=2.0)
    assert m.mode == "FLOW"
    np.testing.assert_allclose(m.rgb[0], [[1, 0, 0], [1, 1, 1]], atol=1e-6)


def test_colorbar_and_rgba():
    bar = cm.colorbar("DIVERGING", 5)
    np.testing.assert_allclose(bar, [hx("2166ac"), hx("92c5de"), hx("f7f7f7"), hx("f4a582"), hx("b2182b")],
                               atol=1e-6)
    np.testing.assert_allclose(cm.colorbar("SEQUENTIAL", 2), [hx("440154"), hx("fde725")], atol=1e-6)
    a = cm.rgba(np.zeros((2, 2, 3)), 0.25)
    assert a.shape == (2, 2, 4) and np.all(a[..., 3] == 0.25)
    with pytest.raises(ValueError, match="colour map"):
        cm.colorize("grad_fd", np.zeros((1, 1, 3)), "JET")
