"""The reports' PNG writer: 256-colour palette PNGs, written atomically, that look like Matplotlib's render."""

import io

import numpy as np
import pytest
from PIL import Image

from sb3_mprs.experiments.report import figures


def _figure():
    fig, (ax,) = figures.new_figure(1, figsize=(4.0, 3.0))
    xs = np.linspace(0.0, 1.0, 200)
    for k, colour in enumerate(("tab:blue", "tab:orange", "tab:green")):
        ys = np.sin(xs * (k + 2) * 3.0)
        ax.plot(xs, ys, color=colour, label=f"line {k}")
        ax.fill_between(xs, ys - 0.2, ys + 0.2, color=colour, alpha=0.12)
    ax.imshow(np.random.default_rng(0).random((20, 20)), extent=(0.0, 0.3, -1.0, -0.7), cmap="viridis")
    ax.legend()
    return fig


def test_a_report_png_is_a_palette_png_close_to_matplotlibs_render(tmp_path):
    fig = _figure()
    path = figures.save_png(fig, tmp_path / "figure.png")
    rgba = io.BytesIO()
    fig.savefig(rgba, format="png", dpi=figures.DPI)
    rgba.seek(0)
    with Image.open(rgba) as image:
        reference = np.asarray(image.convert("RGB"), dtype=float)
    with Image.open(path) as image:
        assert image.mode == "P"
        assert len(image.getcolors(maxcolors=1024)) <= figures.PNG_COLOURS
        saved = np.asarray(image.convert("RGB"), dtype=float)
    assert saved.shape == reference.shape == (3 * figures.DPI, 4 * figures.DPI, 3)
    error = np.abs(saved - reference)
    assert error.mean() < 1.5, error.mean()  # on a 0-255 scale; the white background and the lines are exact
    assert np.mean(error.max(axis=2) == 0.0) > 0.9
    assert path.stat().st_size < 0.6 * len(rgba.getvalue())
    assert not [p for p in tmp_path.iterdir() if p.name != "figure.png"]  # no temporary file left


def test_a_failed_write_leaves_no_file(tmp_path, monkeypatch):
    fig = _figure()

    def broken(self, *args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", broken)
    with pytest.raises(OSError, match="disk full"):
        figures.save_png(fig, tmp_path / "figure.png")
    assert list(tmp_path.iterdir()) == []
