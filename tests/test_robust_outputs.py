"""Robustness, class 1: a published output is a valid one (docs/robustness.md).

OpenCV's video writer fails without a word; every video is read back and its frames counted before it is
renamed into place, and an ending it cannot write is refused before any work. A full disk is a file-size
limit on the child process (writes fail with EFBIG), which needs no root.
"""

from __future__ import annotations

from pushtrack.cli import main
from tests._robust import error_line, hidden, last_line, run_limited


def test_record_onto_a_full_disk_publishes_no_unreadable_video(tmp_path, scene_yaml):
    out = tmp_path / "set"
    result = run_limited(["record", out, "--object", "box", "--trials", "1", "--jobs", "1",
                          "--scene", scene_yaml], max_bytes=8000)  # the text files fit, the video does not
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert "video.mp4: cannot write the video: 0 of its 7 frames read back" in last_line(result.stderr)
    assert not out.exists()  # no trial, and no empty set of this run's making


def test_track_overlay_onto_a_full_disk_publishes_nothing(tmp_path, tiny_set):
    tracks = tmp_path / "tracks"
    result = run_limited(["track", tiny_set / "trial_0000", "--motion", "cv", "--particles", "3",
                          "--out", tracks / "t.txt", "--overlay", tracks / "o.mp4"], max_bytes=8000)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert last_line(result.stderr).endswith("o.mp4: cannot write the video: 0 of its 7 frames read back (is the"
                                             " disk full?)")
    assert not tracks.exists()  # neither the track nor the overlay, nor their folder


def test_predict_onto_a_full_disk_leaves_nothing(tmp_path, tiny_set):
    out = tmp_path / "p" / "P.txt"
    result = run_limited(["predict", tiny_set / "trial_0000", "--predictor", "static", "--out", out],
                         max_bytes=100)
    assert result.returncode == 2, result.stderr
    assert last_line(result.stderr) == f"pushtrack predict: error: {out}: cannot write: File too large"
    assert not (tmp_path / "p").exists()


def test_track_overlay_with_an_ending_it_cannot_write_is_refused_before_the_work(tmp_path, tiny_set, capsys):
    for name in ("o.png", "o.avi", "o"):
        code = main(["track", str(tiny_set / "trial_0000"), "--motion", "cv", "--particles", "3",
                     "--out", str(tmp_path / "t.txt"), "--overlay", str(tmp_path / name)])
        assert code == 2
        assert "must end in .mp4" in error_line(capsys)
        assert list(tmp_path.iterdir()) == []  # not even the track


def test_track_overlay_that_is_written_reads_back_whole(tmp_path, tiny_set):
    from predictors.formats.video import count_frames

    assert main(["track", str(tiny_set / "trial_0000"), "--motion", "cv", "--particles", "3",
                 "--out", str(tmp_path / "t.txt"), "--overlay", str(tmp_path / "o.MP4")]) == 0
    assert count_frames(tmp_path / "o.MP4") == 7
    assert hidden(tmp_path) == []
