"""MVSNet pair.txt reading/writing."""

import pytest

from mvsblocks.io import ViewPair, read_pair, write_pair

HAND_WRITTEN = """3
0
2 1 3134.13 2 1280.5
1
2 0 3134.13 2 955.0
2
1 0 1280.5
"""


def test_read_hand_written(tmp_path):
    path = tmp_path / "pair.txt"
    path.write_text(HAND_WRITTEN)
    pairs = read_pair(path)
    assert pairs == [(0, [(1, 3134.13), (2, 1280.5)]), (1, [(0, 3134.13), (2, 955.0)]), (2, [(0, 1280.5)])]
    assert isinstance(pairs[0], ViewPair) and pairs[1].src_views == [0, 2] and pairs[2].ref_view == 2


def test_tolerates_whitespace(tmp_path):
    path = tmp_path / "pair.txt"
    path.write_text("\n  3 \n\n0\n  2   1 3134.13\t2 1280.5  \n\n1\n2 0 1 2 2\n2\n0\n\n\n")
    pairs = read_pair(path)
    assert pairs[1].sources == [(0, 1.0), (2, 2.0)] and pairs[2].sources == []


def test_round_trip(tmp_path):
    pairs = [(0, [(2, 0.123456789), (1, 1e-7)]), (1, [(0, 5.0)]), (2, [])]
    write_pair(tmp_path / "pair.txt", pairs)
    assert read_pair(tmp_path / "pair.txt") == pairs


def test_id_out_of_range_names_view_and_range(tmp_path):
    path = tmp_path / "pair.txt"
    path.write_text(HAND_WRITTEN.replace("2 0 3134.13 2 955.0", "2 0 3134.13 3 955.0"))
    with pytest.raises(ValueError, match=r"pair\.txt: line 5: source view id 3 is out of range \[0, 3\)"):
        read_pair(path)
    path.write_text(HAND_WRITTEN.replace("\n2\n1 0", "\n7\n1 0"))
    with pytest.raises(ValueError, match=r"line 6: reference view id 7 is out of range \[0, 3\)"):
        read_pair(path)
    with pytest.raises(ValueError, match=r"source view of 0 id 5 is out of range \[0, 2\)"):
        write_pair(tmp_path / "w.txt", [(0, [(5, 1.0)]), (1, [])])


def test_malformed(tmp_path):
    path = tmp_path / "pair.txt"
    path.write_text(HAND_WRITTEN.replace("2 1 3134.13 2 1280.5", "3 1 3134.13 2 1280.5"))
    with pytest.raises(ValueError, match=r"line 3: expected 'num_src' followed by 3 \(id, score\) pairs"):
        read_pair(path)
    path.write_text(HAND_WRITTEN.replace("1 0 1280.5", "1 0 high"))
    with pytest.raises(ValueError, match="line 7: expected a float score"):
        read_pair(path)
    path.write_text("4\n" + HAND_WRITTEN.split("\n", 1)[1])
    with pytest.raises(ValueError, match="declares 4 views but the file lists 3"):
        read_pair(path)
    path.write_text(HAND_WRITTEN.replace("\n2\n1 0", "\n0\n1 0"))
    with pytest.raises(ValueError, match="line 6: reference view 0 listed twice"):
        read_pair(path)
    path.write_text("")
    with pytest.raises(ValueError, match="empty pair file"):
        read_pair(path)


def test_missing_and_overwrite(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"pair\.txt"):
        read_pair(tmp_path / "pair.txt")
    write_pair(tmp_path / "pair.txt", [(0, [])])
    with pytest.raises(FileExistsError):
        write_pair(tmp_path / "pair.txt", [(0, [])])
