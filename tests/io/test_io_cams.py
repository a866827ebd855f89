"""MVSNet cam.txt reading/writing."""

import numpy as np
import pytest

from mvsblocks.io import CamFile, read_cam, write_cam

E = np.array(
    [[0.970263, 0.00747983, 0.241939, -191.02], [-0.0147429, 0.999493, 0.0282234, 3.28832],
     [-0.241605, -0.030951, 0.969881, 22.5401], [0.0, 0.0, 0.0, 1.0]]
)  # fmt: skip
K = np.array([[361.54125, 0.0, 82.900625], [0.0, 360.3975, 66.383875], [0.0, 0.0, 1.0]])

HAND_WRITTEN = """extrinsic
0.970263 0.00747983 0.241939 -191.02
-0.0147429 0.999493 0.0282234 3.28832
-0.241605 -0.030951 0.969881 22.5401
0.0 0.0 0.0 1.0

intrinsic
361.54125 0.0 82.900625
0.0 360.3975 66.383875
0.0 0.0 1.0

425.0 2.5
"""


def test_read_hand_written_dtu_cam(tmp_path):
    path = tmp_path / "00000000_cam.txt"
    path.write_text(HAND_WRITTEN)
    cam = read_cam(path)
    np.testing.assert_array_equal(cam.extrinsic, E)
    np.testing.assert_array_equal(cam.intrinsic, K)
    assert (cam.depth_min, cam.depth_interval, cam.depth_num, cam.depth_max) == (425.0, 2.5, None, None)


def test_extra_whitespace_and_trailing_lines(tmp_path):
    messy = HAND_WRITTEN.replace("425.0 2.5", "425.0 2.5 192.0 905.0").replace(" ", "   \t ")
    messy = "\n  extrinsic  \n" + messy.split("\n", 1)[1].replace("\n\nintrinsic", "\n\n\n   INTRINSIC\n")
    messy += "\n\nsome trailing note\n"
    path = tmp_path / "messy_cam.txt"
    path.write_text(messy)
    cam = read_cam(path)
    np.testing.assert_array_equal(cam.intrinsic, K)
    assert (cam.depth_num, cam.depth_max) == (192, 905.0)
    assert isinstance(cam.depth_num, int)


@pytest.mark.parametrize(("num", "dmax"), [(None, None), (192, None), (64, 987.654321)])
def test_round_trip(tmp_path, num, dmax):
    cam = CamFile(E, K, 425.0, 2.5 * 1.06, num, dmax)
    path = tmp_path / "cam.txt"
    write_cam(path, cam)
    out = read_cam(path)
    np.testing.assert_array_equal(out.extrinsic, E)  # shortest round-trip text: exact
    np.testing.assert_array_equal(out.intrinsic, K)
    assert out[2:] == cam[2:]
    text = path.read_text().splitlines()
    assert text[0] == "extrinsic" and text[5] == "" and text[6] == "intrinsic" and text[10] == ""


def test_malformed_row_names_file_and_line(tmp_path):
    path = tmp_path / "bad_cam.txt"
    path.write_text(HAND_WRITTEN.replace("-0.0147429 0.999493 0.0282234 3.28832", "-0.0147429 0.999493 0.0282234"))
    with pytest.raises(ValueError, match=r"bad_cam\.txt: line 3: expected 4 numbers for the extrinsic row"):
        read_cam(path)
    path.write_text(HAND_WRITTEN.replace("0.0 360.3975 66.383875", "0.0 abc 66.383875"))
    with pytest.raises(ValueError, match="line 9: expected 3 numbers for the intrinsic row"):
        read_cam(path)


def test_missing_header_depth_line_and_bad_depth_num(tmp_path):
    path = tmp_path / "cam.txt"
    path.write_text(HAND_WRITTEN.replace("intrinsic", "intrinsics"))
    with pytest.raises(ValueError, match="line 7: expected the 'intrinsic' header"):
        read_cam(path)
    path.write_text(HAND_WRITTEN.replace("425.0 2.5", ""))
    with pytest.raises(ValueError, match="file ended early, expected the depth line"):
        read_cam(path)
    path.write_text(HAND_WRITTEN.replace("425.0 2.5", "425.0 2.5 19.5"))
    with pytest.raises(ValueError, match="line 12: depth_num must be a positive integer"):
        read_cam(path)
    path.write_text(HAND_WRITTEN.replace("425.0 2.5", "425.0"))
    with pytest.raises(ValueError, match="line 12: expected 2 or 3 or 4 numbers"):
        read_cam(path)


def test_missing_file_and_overwrite(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"absent_cam\.txt"):
        read_cam(tmp_path / "absent_cam.txt")
    cam = CamFile(E, K, 425.0, 2.5)
    write_cam(tmp_path / "c.txt", cam)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_cam(tmp_path / "c.txt", cam)
    write_cam(tmp_path / "c.txt", cam._replace(depth_min=1.0), overwrite=True)
    assert read_cam(tmp_path / "c.txt").depth_min == 1.0


def test_write_validates(tmp_path):
    with pytest.raises(ValueError, match=r"`cam.extrinsic` must have shape \(4, 4\)"):
        write_cam(tmp_path / "a.txt", CamFile(np.eye(3), K, 1.0, 1.0))
    with pytest.raises(ValueError, match=r"depth_max` needs `cam\.depth_num"):
        write_cam(tmp_path / "b.txt", CamFile(E, K, 1.0, 1.0, None, 5.0))
