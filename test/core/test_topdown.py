"""The top-down picture: size, colours at the objects, walls, pre-grasp arrow, overlays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.image import imread

from m4m_core.render.topdown import (
    IMMOVABLE_COLOR,
    MOVABLE_COLOR,
    OOI_COLOR,
    WALL_COLOR,
    X_LIMITS,
    Y_LIMITS,
    Layer,
    render_topdown,
    topdown_figure,
)
from m4m_core.scene import Scene
from m4m_core.scene.library import load_reference_scene

PINK = (1.0, 0.4, 0.7)


def _pink_path(ax: Axes) -> None:
    ax.plot([0.2, 0.3], [-1.0, -1.0], color=PINK, linewidth=4, zorder=Layer.PATHS)


def _pixel(scene: Scene, image: np.ndarray, x: float, y: float) -> np.ndarray:
    """RGB of the PNG at planning-frame (x, y), located with the figure's own transform."""
    figure = topdown_figure(scene)
    figure.canvas.draw()
    col, row_from_bottom = figure.axes[0].transData.transform((x, y))
    row = image.shape[0] - round(row_from_bottom)
    return np.asarray(image[row, round(col), :3])


@pytest.fixture(scope='module')
def picture(tmp_path_factory: pytest.TempPathFactory) -> tuple[Scene, np.ndarray]:
    scene = load_reference_scene(300000)
    path = render_topdown(scene, tmp_path_factory.mktemp('td') / 'scene.png')
    return scene, imread(path)


def test_the_png_has_the_requested_size(tmp_path: Path) -> None:
    scene = load_reference_scene(0)
    path = render_topdown(scene, tmp_path / 'a.png', size_inches=(4.0, 3.0), dpi=50)
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert imread(path).shape[:2] == (150, 200)


def test_objects_are_filled_with_their_kind_colour(picture: tuple[Scene, np.ndarray]) -> None:
    scene, image = picture
    cases = [(scene.ooi, OOI_COLOR), (scene.obstacles[0], IMMOVABLE_COLOR)]
    cases += [(obj, MOVABLE_COLOR) for obj in scene.movables[:3]]
    for obj, colour in cases:
        x, y, _ = obj.pose.position
        # Beside the id label, still well inside the object.
        inside = y - 0.6 * min(obj.half_extents[:2])
        assert _pixel(scene, image, x, inside) == pytest.approx(colour, abs=0.03), obj.id


def test_walls_are_gray_and_the_view_spans_the_reference_limits(
    picture: tuple[Scene, np.ndarray],
) -> None:
    scene, image = picture
    assert _pixel(scene, image, 1.10, -0.5) == pytest.approx(WALL_COLOR, abs=0.03)
    assert _pixel(scene, image, 0.8, -0.92) == pytest.approx(WALL_COLOR, abs=0.03)
    figure = topdown_figure(scene)
    ax = figure.axes[0]
    assert ax.get_xlim() == pytest.approx(X_LIMITS)
    assert ax.get_ylim() == pytest.approx(Y_LIMITS)
    labels = {t.get_text() for t in ax.texts}
    assert labels == {str(o.id) for o in scene.objects if o.id > 5}


def test_the_pregrasp_arrow_is_black(picture: tuple[Scene, np.ndarray]) -> None:
    scene, image = picture
    assert scene.pregrasp is not None
    gx, gy, _ = scene.pregrasp.position
    ox, oy, _ = scene.ooi.pose.position
    # A third of the way from the pre-grasp toward the OoI lies on the arrow's shaft.
    x, y = gx + (ox - gx) / 3, gy + (oy - gy) / 3
    assert _pixel(scene, image, x, y) == pytest.approx((0, 0, 0), abs=0.15)


def test_overlays_are_drawn(tmp_path: Path) -> None:
    scene = load_reference_scene(0)
    image = imread(render_topdown(scene, tmp_path / 'o.png', overlays=[_pink_path]))
    assert _pixel(scene, image, 0.25, -1.0) == pytest.approx(PINK, abs=0.03)
    plain = imread(render_topdown(scene, tmp_path / 'p.png'))
    assert _pixel(scene, plain, 0.25, -1.0) == pytest.approx((1, 1, 1), abs=0.03)
