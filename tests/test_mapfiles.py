"""Map-file loaders and writers on hand-made files (map_server semantics, MovingAI, round trips)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from service.core import GridMap, InvalidMap, load_map
from service.core.mapfiles import load_map_bytes, read_scen, save_map


def write_image(path: Path, pixels: list | np.ndarray) -> Path:
    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(path)
    return path


def write_yaml(path: Path, image: str = "map.pgm", **keys: object) -> Path:
    doc = {"image": image, "resolution": 0.05, "origin": [0.0, 0.0, 0.0], **keys}
    path.write_text(yaml.safe_dump({k: v for k, v in doc.items() if v is not None}))
    return path


def ros_map(tmp_path: Path, pixels: list | np.ndarray, **keys: object) -> GridMap:
    write_image(tmp_path / "map.png", pixels)
    return load_map(write_yaml(tmp_path / "map.yaml", image="map.png", **keys))


# --------------------------------------------------------------------------- flip
def test_yaml_image_top_row_becomes_highest_y(tmp_path: Path) -> None:
    pixels = np.full((3, 4), 254)
    pixels[0, 1] = 0  # image row 0 is the top
    grid = ros_map(tmp_path, pixels, origin=[-1.0, 2.0, 0.0])
    assert grid.shape == (3, 4)
    assert grid.data[2, 1] == 100 and (grid.data != 0).sum() == 1
    x, y = grid.cell_to_world(1, 2)
    assert (x, y) == pytest.approx((-1.0 + 1.5 * 0.05, 2.0 + 2.5 * 0.05))


def test_plain_image_is_flipped_and_takes_resolution(tmp_path: Path) -> None:
    pixels = np.full((2, 3), 255)
    pixels[0, 2] = 0
    grid = load_map(write_image(tmp_path / "m.pgm", pixels), resolution=0.1)
    assert grid.resolution == 0.1 and grid.origin == (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(grid.data, [[0, 0, 0], [0, 0, 100]])
    assert load_map(tmp_path / "m.pgm").resolution == 1.0


def test_movingai_top_row_becomes_highest_y_and_symbols(tmp_path: Path) -> None:
    path = tmp_path / "m.map"
    path.write_text("type octile\nheight 2\nwidth 7\nmap\n@.GSTOW\n.......\n")
    grid = load_map(path)
    np.testing.assert_array_equal(grid.data, [[0] * 7, [100, 0, 0, 0, 100, 100, 100]])


def test_scenario_cells_convert_to_grid_rows(tmp_path: Path) -> None:
    path = tmp_path / "m.map.scen"
    path.write_text("version 1\n3\tm.map\t7\t2\t0\t0\t6\t1\t6.00000000\n")
    (scen,) = read_scen(path)
    assert (scen.bucket, scen.map_name, scen.width, scen.height) == (3, "m.map", 7, 2)
    assert scen.start_cell == (0, 1) and scen.goal_cell == (6, 0)
    assert scen.optimal_length == 6.0


def test_shipped_scenarios_start_and_goal_on_free_cells(movingai_dir: Path) -> None:
    grid = load_map(movingai_dir / "den312d.map")
    scens = read_scen(movingai_dir / "den312d.map.scen")
    assert len(scens) > 100
    cells = np.array([s.start_cell + s.goal_cell for s in scens])
    assert (grid.data[cells[:, 1], cells[:, 0]] == 0).all()
    assert (grid.data[cells[:, 3], cells[:, 2]] == 0).all()


# ----------------------------------------------------------------- pixel semantics
def test_trinary_thresholds_are_strict(tmp_path: Path) -> None:
    # p = (255 - v) / 255: 102 -> 0.6 exactly, 204 -> 0.2 exactly (neither side of the threshold)
    grid = ros_map(tmp_path, [[0, 101, 102, 150, 204, 205, 255]], occupied_thresh=0.6,
                   free_thresh=0.2)
    np.testing.assert_array_equal(grid.data[0], [100, 100, -1, -1, -1, 0, 0])


def test_default_thresholds(tmp_path: Path) -> None:
    grid = ros_map(tmp_path, [[89, 90, 191, 192]])
    np.testing.assert_array_equal(grid.data[0], [100, -1, -1, 0])


def test_negate_swaps_black_and_white(tmp_path: Path) -> None:
    grid = ros_map(tmp_path, [[0, 128, 255]], negate=1)
    np.testing.assert_array_equal(grid.data[0], [0, -1, 100])


def test_colour_pixels_use_the_channel_mean(tmp_path: Path) -> None:
    pixels = [[[255, 0, 0], [255, 255, 0], [255, 255, 255]]]  # means 85, 170, 255
    grid = ros_map(tmp_path, pixels)
    np.testing.assert_array_equal(grid.data[0], [100, -1, 0])


def test_trinary_averages_alpha_in(tmp_path: Path) -> None:
    # map_server: in trinary mode the alpha byte counts as a fourth channel
    pixels = [[[0, 0, 0, 255], [255, 255, 255, 0], [255, 255, 255, 255], [0, 0, 0, 0]]]
    grid = ros_map(tmp_path, pixels)  # means 63.75, 191.25, 255, 0
    np.testing.assert_array_equal(grid.data[0], [100, -1, 0, 100])


def test_scale_mode(tmp_path: Path) -> None:
    # v=128: p = 127/255 = 0.498, ratio (p - 0.25) / 0.4 = 0.620, 1 + 98 * ratio = 61.8 -> 61
    # v=100: p = 0.608, ratio 0.895 -> 88.7 -> 88; v=80: p = 0.686 > 0.65 -> 100
    grid = ros_map(tmp_path, [[0, 128, 255, 100, 80]], mode="scale")
    np.testing.assert_array_equal(grid.data[0], [100, 61, 0, 88, 100])
    # v=153: p = 0.4, ratio 0.375 -> 37.75 -> 37
    assert ros_map(tmp_path, [[153]], mode="scale").data[0, 0] == 37


def test_scale_mode_transparent_pixel_is_unknown(tmp_path: Path) -> None:
    pixels = [[[128, 128, 128, 255], [128, 128, 128, 0], [0, 0, 0, 0]]]
    grid = ros_map(tmp_path, pixels, mode="scale")
    np.testing.assert_array_equal(grid.data[0], [61, -1, 100])


def test_raw_mode(tmp_path: Path) -> None:
    grid = ros_map(tmp_path, [[0, 42, 100, 101, 255]], mode="raw")
    np.testing.assert_array_equal(grid.data[0], [0, 42, 100, -1, -1])
    negated = ros_map(tmp_path, [[255, 213, 0]], mode="raw", negate=1)
    np.testing.assert_array_equal(negated.data[0], [0, 42, -1])


def test_grey_alpha_and_palette_images(tmp_path: Path) -> None:
    la = Image.fromarray(np.array([[[0, 255], [255, 255]]], dtype=np.uint8), mode="LA")
    la.save(tmp_path / "map.png")
    grid = load_map(write_yaml(tmp_path / "map.yaml", image="map.png"))
    np.testing.assert_array_equal(grid.data[0], [100, 0])
    pal = Image.fromarray(np.array([[0, 1]], dtype=np.uint8), mode="P")
    pal.putpalette([255, 255, 255, 0, 0, 0] + [0] * 762)  # index 0 white, 1 black
    pal.save(tmp_path / "map.png")
    grid = load_map(tmp_path / "map.yaml")
    np.testing.assert_array_equal(grid.data[0], [0, 100])


def map_server_pixel(channels: list[int], has_alpha: bool, mode: str, negate: bool,
                     occ_th: float, free_th: float) -> int:
    """ROS 1 map_server's per-pixel rule, transcribed loop for loop (the reference)."""
    averaged = channels if (mode == "trinary" or not has_alpha) else channels[:-1]
    color_avg = sum(averaged) / len(averaged)
    alpha = channels[-1] if has_alpha else 1
    if negate:
        color_avg = 255 - color_avg
    if mode == "raw":
        return int(color_avg) if int(color_avg) <= 100 else -1
    occ = (255 - color_avg) / 255.0
    if occ > occ_th:
        return 100
    if occ < free_th:
        return 0
    if mode == "trinary" or alpha < 1.0:
        return -1
    return int(1 + 98 * (occ - free_th) / (occ_th - free_th))


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("negate", [0, 1])
def test_pixels_match_map_server_reference(tmp_path: Path, channels: int, mode: str,
                                           negate: int) -> None:
    rng = np.random.default_rng(channels * 10 + negate)
    shape = (9, 11) if channels == 1 else (9, 11, channels)
    pixels = rng.integers(0, 256, shape, dtype=np.uint8)
    flat = pixels.reshape(shape[0], shape[1], -1)  # a view
    flat[0, :8] = np.array([102, 204, 0, 255, 101, 205, 100, 153])[:, None]  # p = 0.6, 0.2...
    if channels == 4:
        flat[..., 3][rng.random(shape[:2]) < 0.3] = 0
    for occ_th, free_th in ((0.65, 0.25), (0.6, 0.2)):
        grid = ros_map(tmp_path, pixels, mode=mode, negate=negate, occupied_thresh=occ_th,
                       free_thresh=free_th)
        want = [[map_server_pixel(flat[r, c].tolist(), channels == 4, mode, bool(negate),
                                  occ_th, free_th) for c in range(shape[1])]
                for r in range(shape[0])]
        np.testing.assert_array_equal(grid.data, np.array(want)[::-1])


# ------------------------------------------------------------------- round trips
def sample_grid(values: tuple[int, ...] = (-1, 0, 100), seed: int = 3) -> GridMap:
    rng = np.random.default_rng(seed)
    data = rng.choice(np.array(values, dtype=np.int8), size=(13, 21))
    return GridMap(data, 0.05, (-2.5, 1.25, 0.0))


@pytest.mark.parametrize("name", ["m.yaml", "m.yml", "m.png", "m.pgm"])
def test_round_trip_images(tmp_path: Path, name: str) -> None:
    grid = sample_grid()
    written = save_map(grid, tmp_path / name)
    assert all(p.exists() for p in written)
    back = load_map(tmp_path / name, resolution=None if name.endswith(("yaml", "yml")) else 0.05,
                    origin=None if name.endswith(("yaml", "yml")) else grid.origin)
    np.testing.assert_array_equal(back.data, grid.data)
    assert (back.resolution, back.origin) == (grid.resolution, grid.origin)


def test_round_trip_movingai(tmp_path: Path) -> None:
    grid = sample_grid((0, 100))
    save_map(grid, tmp_path / "m.map")
    back = load_map(tmp_path / "m.map", resolution=0.05, origin=(-2.5, 1.25, 0.0))
    np.testing.assert_array_equal(back.data, grid.data)
    assert (back.resolution, back.origin) == (grid.resolution, grid.origin)


def test_round_trip_yaml_raw_keeps_intermediate_values(tmp_path: Path) -> None:
    grid = sample_grid((-1, 0, 17, 64, 65, 99, 100))
    save_map(grid, tmp_path / "m.yaml")
    assert yaml.safe_load((tmp_path / "m.yaml").read_text())["mode"] == "raw"
    np.testing.assert_array_equal(load_map(tmp_path / "m.yaml").data, grid.data)


def test_shipped_movingai_round_trip(tmp_path: Path, movingai_dir: Path) -> None:
    grid = load_map(movingai_dir / "den312d.map")
    save_map(grid, tmp_path / "den.map")
    save_map(grid, tmp_path / "den.yaml")
    np.testing.assert_array_equal(load_map(tmp_path / "den.map").data, grid.data)
    np.testing.assert_array_equal(load_map(tmp_path / "den.yaml").data, grid.data)


def test_bytes_entry_points_match_files(tmp_path: Path) -> None:
    grid = sample_grid()
    save_map(grid, tmp_path / "m.yaml")
    save_map(grid, tmp_path / "m.png")
    yaml_bytes, pgm_bytes = (tmp_path / "m.yaml").read_bytes(), (tmp_path / "m.pgm").read_bytes()
    from_yaml = load_map_bytes(yaml_bytes, "yaml", image=pgm_bytes)
    from_png = load_map_bytes((tmp_path / "m.png").read_bytes(), ".png", resolution=0.05,
                              origin=grid.origin)
    moving = sample_grid((0, 100))
    save_map(moving, tmp_path / "m.map")
    from_map = load_map_bytes((tmp_path / "m.map").read_bytes(), "upload.map", resolution=0.05,
                              origin=grid.origin)
    for back, want in ((from_yaml, grid), (from_png, grid), (from_map, moving)):
        np.testing.assert_array_equal(back.data, want.data)
        assert (back.resolution, back.origin) == (0.05, grid.origin)


def test_override_resolution_and_origin_of_yaml(tmp_path: Path) -> None:
    grid = ros_map(tmp_path, [[0, 255]])
    over = load_map(tmp_path / "map.yaml", resolution=0.5, origin=(1.0, 2.0, 0.0))
    assert (grid.resolution, over.resolution, over.origin) == (0.05, 0.5, (1.0, 2.0, 0.0))


# ------------------------------------------------------------------- malformed
YAML_CASES = [
    ({"image": None}, "image"),
    ({"image": 5}, "image"),
    ({"resolution": None}, "resolution"),
    ({"resolution": "abc"}, "resolution"),
    ({"resolution": -0.05}, "resolution"),
    ({"resolution": float("nan")}, "resolution"),
    ({"origin": None}, "origin"),
    ({"origin": [0.0, 0.0]}, "origin"),
    ({"origin": [0.0, "x", 0.0]}, "origin"),
    ({"origin": [0.0, 0.0, 0.5]}, "origin"),
    ({"negate": 2}, "negate"),
    ({"negate": "yes please"}, "negate"),
    ({"occupied_thresh": 1.5}, "occupied_thresh"),
    ({"occupied_thresh": "high"}, "occupied_thresh"),
    ({"free_thresh": 0.7}, "free_thresh"),
    ({"mode": "fuzzy"}, "mode"),
]


@pytest.mark.parametrize(("keys", "field"), YAML_CASES)
def test_bad_yaml_field_names_file_and_field(tmp_path: Path, keys: dict, field: str) -> None:
    write_image(tmp_path / "map.pgm", [[0, 255]])
    doc = {"image": "map.pgm", "resolution": 0.05, "origin": [0.0, 0.0, 0.0], **keys}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({k: v for k, v in doc.items() if v is not None}))
    with pytest.raises(InvalidMap) as err:
        load_map(path)
    assert err.value.field == field
    assert str(path) in str(err.value) and field in str(err.value)


@pytest.mark.parametrize(("text", "field"), [
    ("image: [unclosed\nresolution: 0.05\n", "line 2"),  # where the parser notices
    ("resolution: 0.05\norigin: [0, 0, 0]\n  bad: indent\n", "line 3"),
    ("- just\n- a list\n", "yaml"),
])
def test_unparsable_yaml(tmp_path: Path, text: str, field: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InvalidMap) as err:
        load_map(path)
    assert err.value.field == field and str(path) in str(err.value)


def test_missing_and_corrupt_images(tmp_path: Path) -> None:
    yaml_path = write_yaml(tmp_path / "m.yaml", image="nowhere.pgm")
    with pytest.raises(InvalidMap, match="nowhere.pgm") as err:
        load_map(yaml_path)
    assert err.value.field == "path"
    (tmp_path / "nowhere.pgm").write_bytes(b"P5\n4 4\n255\n\x00\x01")  # truncated pixel data
    with pytest.raises(InvalidMap, match="nowhere.pgm") as err:
        load_map(yaml_path)
    assert err.value.field == "image"
    (tmp_path / "junk.png").write_bytes(b"not an image at all")
    with pytest.raises(InvalidMap, match="junk.png") as err:
        load_map(tmp_path / "junk.png")
    assert err.value.field == "image"


def test_sixteen_bit_image_is_refused(tmp_path: Path) -> None:
    Image.fromarray(np.array([[0, 65535]], dtype=np.uint16)).save(tmp_path / "deep.png")
    with pytest.raises(InvalidMap, match="8-bit") as err:
        load_map(tmp_path / "deep.png")
    assert err.value.field == "image"


@pytest.mark.parametrize(("text", "field", "reason"), [
    ("height 1\nwidth 2\nmap\n..\n", "type", "missing"),
    ("type hex\nheight 1\nwidth 2\nmap\n..\n", "line 1", "octile"),
    ("type octile\nheight x\nwidth 2\nmap\n..\n", "line 2", "positive integer"),
    ("type octile\nheight 1\nwidth 0\nmap\n..\n", "line 3", "positive integer"),
    ("type octile\nheight 1\nheight 1\nwidth 2\nmap\n..\n", "line 3", "duplicate"),
    ("type octile\nheight 1\nwidth 2\nsize 4\nmap\n..\n", "line 4", "expected"),
    ("type octile\nheight 1\nwidth 2\n..\n", "line 4", "expected"),
    ("type octile\nheight 1\nwidth 2\n", "line 4", "'map' line"),
    ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", "line 6", "2 characters"),
    ("type octile\nheight 3\nwidth 3\nmap\n...\n...\n", "line 7", "found 2"),
    ("type octile\nheight 1\nwidth 3\nmap\n...\n@@@\n", "line 6", "after the last"),
])
def test_bad_movingai_names_line(tmp_path: Path, text: str, field: str, reason: str) -> None:
    path = tmp_path / "bad.map"
    assert f"{path}: {field}" in str(rejected(load_map, path, text, field, reason))


def test_non_ascii_movingai(tmp_path: Path) -> None:
    path = tmp_path / "bad.map"
    path.write_bytes("type octile\nheight 1\nwidth 1\nmap\n\u00e9\n".encode())
    with pytest.raises(InvalidMap, match="ASCII"):
        load_map(path)


@pytest.mark.parametrize(("text", "field", "reason"), [
    ("version 2\n", "line 1", "version 1"),
    ("version 1\n0\tm.map\t4\t4\t0\t0\t1\n", "line 2", "9 columns"),
    ("version 1\n0\tm.map\t4\t4\t0\t0\t1\t1\t1.4\n0\tm.map\t4\t4\t0\ta\t1\t1\t1.4\n", "line 3",
     "bad number"),
    ("version 1\n0\tm.map\t4\t4\t0\t4\t1\t1\t1.4\n", "line 2", "outside"),
    ("version 1\n0\tm.map\t4\t4\t0\t0\t1\t1\t-1\n", "line 2", "optimal"),
])
def test_bad_scen_names_line(tmp_path: Path, text: str, field: str, reason: str) -> None:
    path = tmp_path / "bad.scen"
    assert str(path) in str(rejected(read_scen, path, text, field, reason))


def rejected(read: Callable[[Path], object], path: Path, text: str, field: str,
             reason: str) -> InvalidMap:
    """The error of ``read`` on a file ``path`` holding ``text``: an ``InvalidMap`` matching
    ``reason`` and naming ``field``."""
    path.write_text(text)
    with pytest.raises(InvalidMap, match=reason) as err:
        read(path)
    assert err.value.field == field
    return err.value


def test_unknown_suffix_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InvalidMap, match=r"'\.txt'") as err:
        load_map(tmp_path / "map.txt")
    assert err.value.field == "suffix"
    with pytest.raises(InvalidMap, match="missing.map") as err:
        load_map(tmp_path / "missing.map")
    assert err.value.field == "path"
    with pytest.raises(InvalidMap, match="suffix") as err:
        load_map_bytes(b"", "bmp")
    with pytest.raises(InvalidMap) as err:
        load_map_bytes(b"image: m.pgm\n", "yaml")
    assert err.value.field == "image"


def test_grid_errors_name_the_file(tmp_path: Path) -> None:
    grid_path = write_yaml(tmp_path / "m.yaml", image="m.pgm")
    write_image(tmp_path / "m.pgm", [[0, 255]])
    with pytest.raises(InvalidMap, match="m.yaml") as err:
        load_map(grid_path, resolution=float("nan"))
    assert err.value.field == "resolution"


def test_save_refuses_values_the_format_cannot_hold(tmp_path: Path) -> None:
    with pytest.raises(InvalidMap, match="0 and 100") as err:
        save_map(sample_grid(), tmp_path / "m.map")
    assert err.value.field == "data"
    with pytest.raises(InvalidMap, match="-1, 0 and 100"):
        save_map(sample_grid((0, 37)), tmp_path / "m.png")
    with pytest.raises(InvalidMap, match="suffix"):
        save_map(sample_grid(), tmp_path / "m.bmp")
    assert not any(tmp_path.iterdir())
