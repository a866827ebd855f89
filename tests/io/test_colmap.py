"""COLMAP TEXT model reader and the importer into the evaluation layout."""

import math

import numpy as np
import pytest

from mvsblocks.io import (
    colmap_intrinsics,
    import_colmap,
    qvec_to_rotmat,
    read_cam,
    read_cameras_text,
    read_colmap_model,
    read_image,
    read_images_text,
    read_pair,
    read_points3d_text,
    view_selection_scores,
    write_image,
)

S = math.sqrt(0.5)

CAMERAS = """# Camera list with one line of data per camera:
#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]
# Number of cameras: 3
1 PINHOLE 96 64 60.0 61.0 48.0 32.0
2 SIMPLE_RADIAL 96 64 60.0 48.0 32.0 0.0
3 RADIAL 96 64 60.0 48.0 32.0 0.01 -0.002
"""

IMAGES = f"""# Image list with two lines of data per image:
#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME
#   POINTS2D[] as (X, Y, POINT3D_ID)
# Number of images: 2, mean observations per image: 1
7 {S} 0 0 {S} 1.0 2.0 3.0 1 rot_z90.jpg
10.5 20.25 100 30.0 40.0 -1

3 1 0 0 0 0 0 0 2 empty points.png

"""

POINTS = """# 3D point list with one line of data per point:
#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)
100 0.5 -0.25 9.0 255 128 0 0.75 7 0 3 4
"""


@pytest.fixture
def model_dir(tmp_path):
    (tmp_path / "cameras.txt").write_text(CAMERAS)
    (tmp_path / "images.txt").write_text(IMAGES)
    (tmp_path / "points3D.txt").write_text(POINTS)
    return tmp_path


def test_quaternion_90_degrees_about_z():
    np.testing.assert_allclose(qvec_to_rotmat([S, 0, 0, S]), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(qvec_to_rotmat([2, 0, 0, 0]), np.eye(3))  # normalised first
    rot = qvec_to_rotmat([0.3, -0.5, 0.2, 0.7])
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="non-zero quaternion"):
        qvec_to_rotmat([0, 0, 0, 0])


def test_read_hand_written_model(model_dir):
    model = read_colmap_model(model_dir)
    assert sorted(model.cameras) == [1, 2, 3] and model.cameras[3].model == "RADIAL"
    np.testing.assert_array_equal(model.cameras[1].params, [60.0, 61.0, 48.0, 32.0])
    image = model.images[7]
    assert image.name == "rot_z90.jpg" and image.camera_id == 1
    np.testing.assert_array_equal(image.xys, [[10.5, 20.25], [30.0, 40.0]])
    np.testing.assert_array_equal(image.point3d_ids, [100, -1])
    extrinsic = image.extrinsic()
    np.testing.assert_allclose(extrinsic[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_array_equal(extrinsic[:3, 3], [1, 2, 3])
    empty = model.images[3]
    assert empty.name == "empty points.png" and empty.xys.shape == (0, 2) and empty.point3d_ids.shape == (0,)
    point = model.points3d[100]
    np.testing.assert_array_equal(point.xyz, [0.5, -0.25, 9.0])
    np.testing.assert_array_equal(point.image_ids, [7, 3])
    np.testing.assert_array_equal(point.point2d_idxs, [0, 4])
    assert point.rgb.tolist() == [255, 128, 0] and point.error == 0.75


def test_intrinsics_shift_principal_point_and_handle_distortion(model_dir):
    cameras = read_cameras_text(model_dir / "cameras.txt")
    np.testing.assert_array_equal(colmap_intrinsics(cameras[1]), [[60, 0, 47.5], [0, 61, 31.5], [0, 0, 1]])
    np.testing.assert_array_equal(colmap_intrinsics(cameras[2], pixel_offset=0.0)[:2], [[60, 0, 48], [0, 60, 32]])
    with pytest.raises(ValueError, match=r"non-zero distortion.*image_undistorter.*ignore_distortion=True"):
        colmap_intrinsics(cameras[3])
    assert colmap_intrinsics(cameras[3], ignore_distortion=True)[0, 0] == 60.0


def test_reader_errors(tmp_path, model_dir):
    bad = tmp_path / "bad.txt"
    bad.write_text("# c\n1 OPENCV_FISHEYE 96 64 1 2 3 4 5 6 7 8\n")
    with pytest.raises(ValueError, match=r"bad\.txt: line 2: unsupported camera model 'OPENCV_FISHEYE'.*undistorter"):
        read_cameras_text(bad)
    bad.write_text("1 PINHOLE 96 64 60 61 48\n")
    with pytest.raises(ValueError, match="line 1: model PINHOLE takes 4 parameters, got 3"):
        read_cameras_text(bad)
    bad.write_text("1 1 0 0 0 0 0 0 1 a.png\n1.0 2.0\n")
    with pytest.raises(ValueError, match="line 2: expected 'X Y POINT3D_ID' triples"):
        read_images_text(bad)
    bad.write_text("1 1 0 0 0 0 0 1 a.png\n\n")
    with pytest.raises(ValueError, match="line 1: expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME'"):
        read_images_text(bad)
    bad.write_text("1 0 0 0 1 2 3 0.5 7\n")
    with pytest.raises(ValueError, match="line 1: expected 'POINT3D_ID X Y Z R G B ERROR"):
        read_points3d_text(bad)
    (model_dir / "points3D.txt").unlink()
    (model_dir / "points3D.bin").write_bytes(b"")
    with pytest.raises(FileNotFoundError, match=r"points3D\.txt does not exist.*model_converter"):
        read_colmap_model(model_dir)


def test_view_selection_score_is_the_asymmetric_gaussian():
    point = np.array([[0.0, 0.0, 10.0]])
    angles = [5.0, 4.0, 15.0]  # the peak, 1 sigma below, 1 sigma above
    centres = np.array(
        [[0.0, 0.0, 0.0]] + [[10 * math.sin(math.radians(a)), 0, 10 - 10 * math.cos(math.radians(a))] for a in angles]
    )
    scores = view_selection_scores(centres, point, np.ones((4, 1), bool))
    np.testing.assert_allclose(scores[0, 1:], [1.0, math.exp(-0.5), math.exp(-0.5)], rtol=1e-9)
    np.testing.assert_allclose(scores, scores.T)
    assert np.all(np.diag(scores) == 0)
    scores = view_selection_scores(centres, point, np.array([[True], [False], [True], [True]]))
    assert scores[0, 1] == 0 and scores[1, 0] == 0


# ------------------------------------------------------------------ importer, end to end
H, W, F = 64, 96, 60.0
# Source cameras placed so that their baseline angle to the reference, seen from the scene centre
# (0, 0, 10), is 1, 5 or 20 degrees; MVSNet's score peaks at 5 degrees.
ANGLES = {"b_src5.png": 5.0, "c_src20.jpg": 20.0, "d_src1.png": 1.0}


def _synthetic_model(root):
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-1, 1, 40), rng.uniform(-1, 1, 40), rng.uniform(9, 11, 40)])
    names = ["a_ref.png", *ANGLES]
    centres = [np.zeros(3)] + [
        np.array([10 * math.sin(math.radians(a)), 0.0, 10 - 10 * math.cos(math.radians(a))]) for a in ANGLES.values()
    ]
    quats = [np.array([S, 0, 0, S])] + [np.array([1.0, 0, 0, 0])] * 3  # reference rolled 90 degrees about z
    sparse, images = root / "sparse", root / "images"
    sparse.mkdir()
    images.mkdir()
    (sparse / "cameras.txt").write_text(
        f"1 SIMPLE_PINHOLE {W} {H} {F} {W / 2} {H / 2}\n2 PINHOLE {W} {H} {F} {F} {W / 2} {H / 2}\n"
    )
    lines, true_depths = [], []
    for image_id, (name, centre, q) in enumerate(zip(names, centres, quats), start=1):
        rot = qvec_to_rotmat(q)
        t = -rot @ centre
        cam_points = points @ rot.T + t
        true_depths.append(cam_points[:, 2])
        uv = cam_points[:, :2] / cam_points[:, 2:] * F + np.array([W / 2, H / 2])
        assert np.all((uv > 0) & (uv < [W, H]))
        lines.append(f"{image_id} {' '.join(map(str, q))} {' '.join(map(str, t))} {1 + image_id % 2} {name}")
        lines.append(" ".join(f"{u} {v} {pid}" for pid, (u, v) in enumerate(uv, start=1)))
        write_image(images / name, rng.uniform(size=(H, W, 3)))
    (sparse / "images.txt").write_text("# header\n" + "\n".join(lines) + "\n")
    track = " ".join(f"{i} {p}" for i in range(1, 5) for p in [0])
    (sparse / "points3D.txt").write_text(
        "".join(f"{pid} {x} {y} {z} 1 2 3 0.5 {track}\n" for pid, (x, y, z) in enumerate(points, start=1))
    )
    return sparse, images, names, true_depths


def test_import_colmap_end_to_end(tmp_path):
    sparse, images, names, true_depths = _synthetic_model(tmp_path)
    scan_dir = import_colmap(sparse, images, tmp_path / "out", scan="toy", num_src=2, num_depth=64)
    assert (scan_dir / "image_names.txt").read_text().split() == [
        t for v, n in enumerate(names) for t in (f"{v:08d}", n)
    ]
    for view in range(4):
        cam = read_cam(scan_dir / "cams" / f"{view:08d}_cam.txt")
        assert cam.depth_min <= true_depths[view].min() and cam.depth_max >= true_depths[view].max()
        assert cam.depth_max - cam.depth_min < 1.5 * np.ptp(true_depths[view])
        assert cam.depth_num == 64
        assert cam.depth_min + 63 * cam.depth_interval == pytest.approx(cam.depth_max)
        np.testing.assert_allclose(cam.intrinsic[:2, 2], [W / 2 - 0.5, H / 2 - 0.5])
    np.testing.assert_allclose(
        read_cam(scan_dir / "cams" / "00000000_cam.txt").extrinsic[:3, :3],
        [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
        atol=1e-12,
    )
    pairs = read_pair(scan_dir / "pair.txt")
    # View 1 (5 degrees) is best; 20 degrees (view 2) beats 1 degree (view 3) as sigma is 10 above 5, 1 below.
    assert pairs[0].src_views == [1, 2]
    assert len(pairs[3].sources) == 2
    # Images: PNG and JPEG copied byte for byte.
    assert (scan_dir / "images" / "00000002.jpg").read_bytes() == (images / "c_src20.jpg").read_bytes()
    np.testing.assert_array_equal(read_image(scan_dir / "images" / "00000001.png"), read_image(images / "b_src5.png"))
    with pytest.raises(FileExistsError, match="overwrite=True"):
        import_colmap(sparse, images, tmp_path / "out", scan="toy")
    import_colmap(sparse, images, tmp_path / "out", scan="toy", overwrite=True)
    assert len(read_pair(scan_dir / "pair.txt")[0].sources) == 3


def test_import_colmap_errors(tmp_path):
    sparse, images, _, _ = _synthetic_model(tmp_path)
    (images / "c_src20.jpg").unlink()
    with pytest.raises(FileNotFoundError, match=r"c_src20\.jpg"):
        import_colmap(sparse, images, tmp_path / "out")
    write_image(images / "c_src20.jpg", np.zeros((H // 2, W // 2, 3)))
    with pytest.raises(ValueError, match=r"c_src20\.jpg is 48x32 but camera 2 is 96x64.*image_undistorter"):
        import_colmap(sparse, images, tmp_path / "out")
    assert not (tmp_path / "out" / "scan1").exists()
    (sparse / "cameras.txt").write_text(f"1 SIMPLE_RADIAL {W} {H} {F} 48 32 0.1\n2 PINHOLE {W} {H} {F} {F} 48 32\n")
    with pytest.raises(ValueError, match="camera 1 \\(SIMPLE_RADIAL\\) has non-zero distortion"):
        import_colmap(sparse, images, tmp_path / "out")
    (sparse / "cameras.txt").write_text(f"2 PINHOLE {W} {H} {F} {F} 48 32\n")
    with pytest.raises(ValueError, match=r"uses camera 1, which cameras\.txt does not define"):
        import_colmap(sparse, images, tmp_path / "out")


def test_import_colmap_of_a_model_read_already_writes_the_same_scene(tmp_path):
    sparse, images, _, _ = _synthetic_model(tmp_path)
    once = import_colmap(sparse, images, tmp_path / "read", scan="toy", num_src=2, num_depth=64)
    given = import_colmap(
        sparse, images, tmp_path / "given", scan="toy", num_src=2, num_depth=64, model=read_colmap_model(sparse)
    )
    files = sorted(p.relative_to(once) for p in once.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(given) for p in given.rglob("*") if p.is_file()) and files
    for name in files:
        assert (once / name).read_bytes() == (given / name).read_bytes(), name
    with pytest.raises(TypeError, match="`model` must be a ColmapModel"):
        import_colmap(sparse, images, tmp_path / "bad", scan="toy", model={"cameras": {}})
