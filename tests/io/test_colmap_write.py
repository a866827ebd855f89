"""write_colmap_text, colmap_model_from_cameras and rotmat_to_qvec.

Oracles: COLMAP's documented TEXT format (hand-written expected lines), the library's readers (a written
model reads back bit for bit), ``qvec_to_rotmat`` and ``colmap_intrinsics`` (the inverses of the new
conversions), and closed-form quaternions of axis rotations.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mvsblocks.io import (
    COLMAP_TEXT_FILES,
    ColmapCamera,
    ColmapImage,
    ColmapModel,
    ColmapPoint3D,
    colmap_intrinsics,
    colmap_model_from_cameras,
    qvec_to_rotmat,
    read_colmap_model,
    read_sparse_model,
    rotmat_to_qvec,
    write_colmap_text,
)


def _random_rotations(n: int, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        q = q * np.sign(np.diag(r))
        out.append(q if np.linalg.det(q) > 0 else -q)
    return out


def _model() -> ColmapModel:
    cameras = {
        1: ColmapCamera(1, "SIMPLE_PINHOLE", 64, 48, np.array([50.0, 32.0, 24.0])),
        3: ColmapCamera(3, "OPENCV", 640, 480, np.array([500.125, 501.0, 320.5, 240.25, 0.01, -0.002, 1e-4, 0.0])),
    }
    qvec = np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
    images = {
        2: ColmapImage(
            2,
            qvec,
            np.array([0.1, -2.5, 1 / 3]),
            3,
            "sub dir/img 01.jpg",
            np.array([[1.5, 2.25], [3.0, 4.0]]),
            np.array([7, -1]),
        ),
        5: ColmapImage(5, np.array([1.0, 0, 0, 0]), np.zeros(3), 1, "b.png", np.zeros((0, 2)), np.zeros(0, np.int64)),
    }
    points = {
        7: ColmapPoint3D(7, np.array([1.0, 2.0, 3.5]), np.array([255, 0, 17]), 0.75, np.array([2]), np.array([0]))
    }
    return ColmapModel(cameras, images, points)


def _assert_models_equal(a: ColmapModel, b: ColmapModel) -> None:
    assert a.cameras.keys() == b.cameras.keys() and a.images.keys() == b.images.keys()
    assert a.points3d.keys() == b.points3d.keys()
    for key, cam in a.cameras.items():
        other = b.cameras[key]
        assert (cam.camera_id, cam.model, cam.width, cam.height) == (
            other.camera_id,
            other.model,
            other.width,
            other.height,
        )
        np.testing.assert_array_equal(cam.params, other.params)
    for key, im in a.images.items():
        other = b.images[key]
        assert (im.image_id, im.camera_id, im.name) == (other.image_id, other.camera_id, other.name)
        for field in ("qvec", "tvec", "xys", "point3d_ids"):
            np.testing.assert_array_equal(getattr(im, field), getattr(other, field))
    for key, p in a.points3d.items():
        other = b.points3d[key]
        assert p.error == other.error
        for field in ("xyz", "rgb", "image_ids", "point2d_idxs"):
            np.testing.assert_array_equal(getattr(p, field), getattr(other, field))


# ------------------------------------------------------------------------------------------- quaternions


@pytest.mark.parametrize(
    ("rotation", "expected"),
    [
        (np.eye(3), [1.0, 0.0, 0.0, 0.0]),
        (np.diag([1.0, -1.0, -1.0]), [0.0, 1.0, 0.0, 0.0]),  # 180° about x: the trace branch fails here
        (np.diag([-1.0, 1.0, -1.0]), [0.0, 0.0, 1.0, 0.0]),
        (np.diag([-1.0, -1.0, 1.0]), [0.0, 0.0, 0.0, 1.0]),
        (np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]), [math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0]),  # 90° about x
    ],
)
def test_quaternions_of_axis_rotations(rotation, expected):
    np.testing.assert_allclose(rotmat_to_qvec(rotation), expected, atol=1e-12)


def test_rotmat_to_qvec_inverts_qvec_to_rotmat():
    rotations = _random_rotations(200)
    # rotations within 1e-4 rad of a half turn, where the trace formula alone loses precision
    for axis in np.eye(3):
        w = math.cos((math.pi - 1e-4) / 2)
        rotations.append(qvec_to_rotmat(np.r_[w, math.sqrt(1 - w * w) * axis]))
    for rotation in rotations:
        q = rotmat_to_qvec(rotation)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        np.testing.assert_allclose(qvec_to_rotmat(q), rotation, atol=1e-12)


@pytest.mark.parametrize(
    ("rotation", "message"),
    [
        (np.diag([1.0, 1.0, -1.0]), "determinant \\+1"),
        (2 * np.eye(3), "orthonormal"),
        (np.eye(4), r"\(3, 3\) matrix, got shape \(4, 4\)"),
        (np.full((3, 3), np.nan), "finite"),
    ],
)
def test_rotmat_to_qvec_refuses_non_rotations(rotation, message):
    with pytest.raises(ValueError, match=message):
        rotmat_to_qvec(rotation)


# ---------------------------------------------------------------------------------------------- writing


def test_a_written_model_reads_back_bit_for_bit(tmp_path):
    model = _model()
    folder = write_colmap_text(tmp_path / "sparse", model)
    assert sorted(p.name for p in folder.iterdir()) == sorted(COLMAP_TEXT_FILES)
    _assert_models_equal(read_colmap_model(folder), model)
    _assert_models_equal(read_sparse_model(folder), model)


def test_the_files_follow_colmaps_text_format(tmp_path):
    """Expected lines written by hand from COLMAP's format description."""
    folder = write_colmap_text(tmp_path, _model())
    data = {
        name: [line for line in (folder / name).read_text().splitlines() if not line.startswith("#")]
        for name in COLMAP_TEXT_FILES
    }
    assert data["cameras.txt"] == [
        "1 SIMPLE_PINHOLE 64 48 50 32 24",
        "3 OPENCV 640 480 500.125 501 320.5 240.25 0.01 -0.002 0.0001 0",
    ]
    pose, points2d, pose5, empty = data["images.txt"]
    assert pose.endswith(" 0.1 -2.5 0.3333333333333333 3 sub dir/img 01.jpg") and pose.startswith("2 ")
    assert points2d == "1.5 2.25 7 3 4 -1" and pose5 == "5 1 0 0 0 0 0 0 1 b.png" and empty == ""
    assert data["points3D.txt"] == ["7 1 2 3.5 255 0 17 0.75 2 0"]


def test_models_from_the_librarys_cameras_invert_the_readers_conventions(tmp_path):
    rng = np.random.default_rng(3)
    rotations = _random_rotations(3, seed=4)
    K = np.stack([np.array([[f, 0, cx], [0, f * 1.01, cy], [0, 0, 1]]) for f, cx, cy in rng.uniform(40, 80, (3, 3))])
    E = np.stack([np.block([[r, rng.normal(size=(3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]) for r in rotations])
    model = colmap_model_from_cameras(K, E, 96, 64, ["v0.png", "v1.png", "v2.png"])
    back = read_colmap_model(write_colmap_text(tmp_path, model))
    for v in range(3):
        image = back.images[v + 1]
        assert image.name == f"v{v}.png" and back.cameras[image.camera_id].model == "PINHOLE"
        np.testing.assert_allclose(colmap_intrinsics(back.cameras[image.camera_id]), K[v], rtol=0, atol=1e-12)
        np.testing.assert_allclose(image.extrinsic(), E[v], rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"intrinsics": np.eye(3)}, r"`intrinsics` must be \(V, 3, 3\)"),
        ({"extrinsics": np.eye(4)[None].repeat(2, 0)}, r"`extrinsics` must be \(V, 4, 4\) with V = 1"),
        ({"names": ["a.png", "b.png"]}, r"`names` must hold one name per view \(1\), got 2"),
        ({"intrinsics": np.array([[[50.0, 1.0, 30], [0, 50, 20], [0, 0, 1]]])}, "no skew"),
        ({"extrinsics": np.diag([1.0, 1.0, -1.0, 1.0])[None]}, "determinant"),
        ({"names": ["/abs.png"]}, "image name"),
    ],
)
def test_models_from_cameras_refuse_bad_cameras(kwargs, message):
    args = {"intrinsics": np.array([[[50.0, 0, 30], [0, 50, 20], [0, 0, 1]]]), "extrinsics": np.eye(4)[None]}
    args = {**args, "width": 64, "height": 48, "names": ["a.png"], **kwargs}
    with pytest.raises(ValueError, match=message):
        colmap_model_from_cameras(**args)


def test_existing_models_are_kept_unless_overwrite(tmp_path):
    write_colmap_text(tmp_path, _model())
    (tmp_path / "notes.md").write_text("mine")
    before = (tmp_path / "images.txt").read_text()
    other = colmap_model_from_cameras(
        np.array([[[50.0, 0, 30], [0, 50, 20], [0, 0, 1]]]), np.eye(4)[None], 64, 48, ["x.png"]
    )
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_colmap_text(tmp_path, other)
    assert (tmp_path / "images.txt").read_text() == before
    write_colmap_text(tmp_path, other, overwrite=True)
    assert [im.name for im in read_colmap_model(tmp_path).images.values()] == ["x.png"]
    assert (tmp_path / "notes.md").read_text() == "mine"  # not the writer's file


def _replace_image(model, **fields):
    image = model.images[2]._replace(**fields)
    return model._replace(images={**model.images, 2: image})


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m._replace(cameras={**m.cameras, 9: m.cameras[1]}), "key 9 holds camera_id 1"),
        (lambda m: _replace_image(m, camera_id=4), "camera_id 4 is not in `model.cameras`"),
        (lambda m: _replace_image(m, name="../up.jpg"), "image name"),
        (lambda m: _replace_image(m, name="trailing.jpg "), "must not start or end with spaces"),
        (lambda m: _replace_image(m, name="b.png"), "repeats an image name"),
        (lambda m: _replace_image(m, tvec=np.array([0.0, np.inf, 0.0])), "image 2 tvec must be finite"),
        (lambda m: _replace_image(m, qvec=np.zeros(4)), "non-zero"),
        (lambda m: _replace_image(m, point3d_ids=np.array([8, -1])), r"point3d_ids \[8\] are not in"),
        (lambda m: _replace_image(m, xys=np.zeros((3, 2))), r"xys must be \(N, 2\) and point3d_ids \(N,\)"),
        (
            lambda m: m._replace(cameras={1: m.cameras[1]._replace(params=np.ones(4)), 3: m.cameras[3]}),
            r"camera 1 \(SIMPLE_PINHOLE\): `params` must have 3 values",
        ),
        (lambda m: m._replace(cameras={**m.cameras, 1: m.cameras[1]._replace(model="FOV")}), "model must be one of"),
        (lambda m: m._replace(points3d={7: m.points3d[7]._replace(rgb=np.array([256, 0, 0]))}), "rgb must be three"),
        (lambda m: m._replace(points3d={7: m.points3d[7]._replace(image_ids=np.array([4]))}), "not in `model.images`"),
    ],
)
def test_bad_models_are_refused_before_anything_is_written(tmp_path, edit, message):
    with pytest.raises(ValueError, match=message):
        write_colmap_text(tmp_path / "sparse", edit(_model()))
    assert not (tmp_path / "sparse").exists()


def test_only_models_are_written():
    with pytest.raises(TypeError, match="`model` must be a ColmapModel, got dict"):
        write_colmap_text("unused", {})
