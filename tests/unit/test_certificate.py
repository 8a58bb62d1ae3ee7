"""The certificate's pure parts: the spec (units, errors), the verdict rule with a failing
term, U = 2 sigma, the rounding of a value with its U, and the hashes against hashlib of
known bytes and hand-built manifests."""

from __future__ import annotations

import hashlib
import math

import pytest

from imu_node.grades import preset
from labtwin_cli import certificate, spec
from labtwin_cli.certificate_html import rounded

ABC_SHA256 = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"  # FIPS 180-2


def test_spec_values_in_their_units_and_si():
    limits = spec.parse_spec({"gyro.bias": "10 deg/h", "accel.bias": "3mg",
                              "gyro.scale_factor": {"limit": "0.05 %", "uncertainty": "20 ppm"},
                              "accel.misalignment": 1e-3, "gyro.misalignment": "5 arcsec"})
    assert limits["gyro.bias"].limit == pytest.approx(10 * math.pi / 180 / 3600, rel=1e-12)
    assert limits["accel.bias"].limit == pytest.approx(3e-3 * 9.80665, rel=1e-12)
    assert limits["gyro.scale_factor"] == spec.Limit(pytest.approx(5e-4), pytest.approx(2e-5))
    assert limits["accel.misalignment"] == spec.Limit(1e-3)
    assert limits["gyro.misalignment"].limit == pytest.approx(5 * math.pi / 648000, rel=1e-12)


@pytest.mark.parametrize("doc, words", [
    ({"gyro.bais": "1 deg/h"}, "term 'gyro.bais' unknown"),
    ({"gyro.bias": "1 ug"}, "unit 'ug' unknown"),
    ({"gyro.bias": "fast"}, "not a number"),
    ({"gyro.bias": "-1 deg/h"}, "finite limit >= 0"),
    ({"gyro.bias": {"uncertainty": "1 deg/h"}}, "limit required"),
    (["gyro.bias"], "expected a mapping")])
def test_a_bad_spec_is_refused_in_one_line_naming_it(doc, words):
    with pytest.raises(spec.SpecError, match=words):
        spec.parse_spec(doc)


def test_a_spec_file_that_is_missing_is_one_line(tmp_path):
    with pytest.raises(spec.SpecError, match="does not exist"):
        spec.load_spec(tmp_path / "none.yaml")
    (tmp_path / "s.yaml").write_text("accel.bias: 2 mg\n")
    assert spec.load_spec(tmp_path / "s.yaml")["accel.bias"].limit == pytest.approx(2e-3 * 9.80665)


def test_verdict_guarded_acceptance_with_a_failing_term():
    limit = spec.Limit(10.0)
    assert spec.verdict(7.0, 2.0, limit) == spec.PASS  # 7 + 2 <= 10
    assert spec.verdict(-9.0, 2.0, limit) == spec.CONDITIONAL  # 9 + 2 > 10 >= 9 - 2
    assert spec.verdict(11.0, 2.0, limit) == spec.CONDITIONAL  # 11 - 2 <= 10
    assert spec.verdict(-12.5, 2.0, limit) == spec.FAIL  # 12.5 - 2 > 10
    assert spec.verdict(1.0, 3.0, spec.Limit(10.0, uncertainty=2.0)) == spec.FAIL  # U > 2
    assert spec.verdict(1.0, 3.0, None) == spec.NO_LIMIT
    assert spec.worst([spec.PASS, spec.FAIL, spec.CONDITIONAL]) == spec.FAIL
    assert spec.worst([spec.PASS, spec.CONDITIONAL]) == spec.CONDITIONAL


def test_rows_carry_u_as_two_sigma_and_the_verdict():
    doc = {"gyro": {"bias": [1e-5, -2e-5, 0.0], "scale_factor": [0.0] * 3,
                    "misalignment": [[0.0] * 3] * 3},
           "sigma": {"gyro": {"bias": [1e-6, 2.5e-6, 0.0], "scale_factor": [0.0] * 3,
                              "misalignment": [[0.0] * 3] * 3}}}
    rows = certificate.estimate_rows(doc, {"gyro.bias": spec.Limit(2.1e-5)})
    bias = [r for r in rows if r.term == "gyro.bias"]
    assert [r.expanded for r in bias] == [2e-6, 5e-6, 0.0]  # 2 x sigma by hand
    assert [r.verdict for r in bias] == [spec.PASS, spec.CONDITIONAL, spec.PASS]
    assert {r.verdict for r in rows if r.term != "gyro.bias"} == {spec.NO_LIMIT}
    assert len([r for r in rows if r.term == "gyro.misalignment"]) == 6  # off-diagonal


def test_value_rounded_to_the_place_of_its_two_digit_u():
    assert rounded(7.2345, 0.0612) == ("7.234", "0.061")
    assert rounded(-1543.2, 112.0) == ("-1540", "110")
    assert rounded(12.34, 6.04) == ("12.3", "6.0")
    assert rounded(5.0, 0.0) == ("5", "0")


def test_hashes_of_known_bytes_and_the_bag_manifest(tmp_path):
    (tmp_path / "abc").write_bytes(b"abc")
    assert certificate.sha256_file(tmp_path / "abc") == ABC_SHA256
    bag = tmp_path / "bag"
    (bag / "sub").mkdir(parents=True)
    (bag / "metadata.yaml").write_bytes(b"abc")
    (bag / "bag.mcap").write_bytes(b"")
    (bag / "sub" / "x").write_bytes(b"\x00" * 3)
    manifest = certificate.bag_manifest(bag)
    empty = hashlib.sha256(b"").hexdigest()
    zeros = hashlib.sha256(b"\x00\x00\x00").hexdigest()
    assert manifest == [("bag.mcap", empty), ("metadata.yaml", ABC_SHA256), ("sub/x", zeros)]
    text = f"{empty}  bag.mcap\n{ABC_SHA256}  metadata.yaml\n{zeros}  sub/x\n"
    assert certificate.manifest_sha256(manifest) == hashlib.sha256(text.encode()).hexdigest()


def test_grade_defaults_are_round_numbers_above_the_data_sheet():
    limits = spec.grade_spec(preset("tactical"), certificate.DISPLAY)
    # gyro bias: max |nominal| 4 deg/h + 3 x 3 deg/h turn-on = 13 -> 20 deg/h
    assert limits["gyro.bias"].limit == pytest.approx(20 * math.pi / 648000, rel=1e-12)
    # accel bias: 2 mg + 3 x 1 mg = 5000 ug -> 10000 ug (strictly above)
    assert limits["accel.bias"].limit == pytest.approx(10000e-6 * 9.80665, rel=1e-12)
    assert limits["accel.scale_factor"].limit == pytest.approx(1000e-6)  # 500 ppm -> 1000
    assert spec.nice_above(13.0) == 20.0 and spec.nice_above(0.2) == 0.5
    assert "gyro.g_sensitivity" not in spec.grade_spec(preset("navigation_rlg"),
                                                       certificate.DISPLAY)  # zero: no limit
