import math

import numpy as np
import pytest

from granflow import measurements as m


GOOD = """# source: a test
# material: glass
theta,R,kind,theta_err
25.1,2,stop,0.3
24.0,5,heap,
"""


def test_parse_reads_columns_by_name_and_metadata():
    data = m.parse(GOOD)
    assert list(data.theta) == [25.1, 24.0] and list(data.kind) == ["stop", "heap"]
    assert data.theta_err[0] == 0.3 and math.isnan(data.theta_err[1]) and np.isnan(data.R_err).all()
    assert data.meta == {"source": "a test", "material": "glass"}
    assert list(data.source) == ["a test", "a test"]
    assert len(data.select("heap")) == 1


def test_round_trip(tmp_path):
    data = m.parse(GOOD)
    path = tmp_path / "points.csv"
    path.write_text(m.dumps(data))
    again = m.load(path)
    np.testing.assert_array_equal(again.theta, data.theta)
    assert list(again.kind) == list(data.kind)


@pytest.mark.parametrize(
    "text, match",
    [
        ("theta,R\n1,2\n", r"line 1: header lacks column\(s\) kind"),
        ("theta,R,kind\n25,abc,stop\n", r"line 2: R 'abc' is not a number"),
        ("# c\ntheta,R,kind\n25,2,stop\n25,2,slope\n", r"line 4: kind = 'slope' must be one of"),
        ("theta,R,kind\n95,2,stop\n", r"line 2: theta = 95 is outside \[0, 90\]"),
        ("theta,R,kind\n25,-1,stop\n", r"line 2: R = -1 must be > 0 and finite"),
        ("theta,R,kind\n25,0,stop\n", r"line 2: R = 0 must be > 0 and finite"),
        ("theta,R,kind\n25,1e999,stop\n", r"line 2: R = inf must be > 0 and finite"),
        ("theta,R,kind\n25,inf,stop\n", r"line 2: R 'inf' is not a number"),
        ("theta,R,kind\nnan,2,stop\n", r"line 2: theta 'nan' is not a number"),
        ("theta,R,kind\n25,2_5,stop\n", r"line 2: R '2_5' is not a number"),
        ("theta,R,kind,theta_err\n25,1,stop,1e999\n", r"line 2: theta_err = inf must be >= 0 and finite"),
        ("theta,R,kind,R\n25,1,stop,7\n", r"line 1: column\(s\) R appear more than once"),
        ("theta,R,kind\n25,\"1,stop\n", r"bad.csv line 2: "),
        ("theta,R,kind,theta_err\n25,1,stop,-0.1\n", r"line 2: theta_err = -0.1 must be >= 0"),
        ("theta,R,kind\n25,1\n", r"line 2: 2 fields, the header has 3"),
        ("theta,R,kind\n", r"no data rows"),
        ("", r"no header line"),
    ],
)
def test_malformed_files_name_the_line(text, match):
    with pytest.raises(ValueError, match=match):
        m.parse(text, name="bad.csv")


def test_stop_law_values():
    # Forterre & Pouliquen (2003): theta -> theta1 = 20.9 deg for thick layers, theta2 = 32.76 deg at h = 0
    assert m.stop_angle_law(0.0) == pytest.approx(32.76, abs=1e-12)
    assert m.stop_angle_law(1e9) == pytest.approx(20.9, abs=1e-6)
    # at h = L the excess of tan over tan(theta1) is halved
    t1, t2 = math.tan(math.radians(20.9)), math.tan(math.radians(32.76))
    assert math.tan(math.radians(m.stop_angle_law(1.65))) == pytest.approx(t1 + 0.5 * (t2 - t1), rel=1e-12)
    law = m.sample_stop_law([1.0, 5.0])
    assert "sampled from the law" in law.source[0] and np.isnan(law.theta_err).all()


def test_utf8_bom_is_accepted(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes("\ufefftheta,R,kind\n25,2,stop\n".encode("utf-8"))
    data = m.load(path)
    assert list(data.theta) == [25.0] and list(data.R) == [2.0]


def test_binary_file_error_names_the_file(tmp_path):
    path = tmp_path / "picture.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe")
    with pytest.raises(ValueError, match=r"picture.png: not a UTF-8 text file"):
        m.load(path)
    nul = tmp_path / "nul.csv"
    nul.write_bytes(b"theta,R,kind\n25,2,stop\x00\n")
    with pytest.raises(ValueError, match=r"nul.csv: not a text file"):
        m.load(nul)


def test_huge_field_is_a_one_line_error_naming_the_line(tmp_path):
    path = tmp_path / "huge.csv"
    path.write_text("theta,R,kind\n25,2,stop\n25,2," + "x" * 5_000_000 + "\n")
    with pytest.raises(ValueError, match=r"huge.csv line 3: field larger than field limit"):
        m.load(path)


def test_make_refuses_what_the_loader_refuses():
    with pytest.raises(ValueError, match=r"point 1: R = 0 must be > 0"):
        m.make([25.0, 24.0], [1.0, 0.0], "stop")
    with pytest.raises(ValueError, match=r"point 0: theta = nan is outside"):
        m.make([float("nan")], [1.0], "stop")
