"""/calibration/result of a finished calibration: the results document's estimates as the
message carries them (SI; the table's non-orthogonality from arcsec to rad)."""

from __future__ import annotations

from lab_interfaces.msg import CalibrationResult
from labtwin.units import ARCSEC


def result_message(estimates: dict, table: dict | None = None) -> CalibrationResult:
    """/calibration/result: the estimates and their 1-sigma (SI), the g-sensitivity and
    the table's non-orthogonality (results.yaml `table`, arcsec -> rad) when estimated."""
    msg = CalibrationResult(success=True)
    for name, est in estimates.items():
        for block, (b, s, m) in ((name, (est.bias, est.scale_factor, est.misalignment)),
                                 (f"{name}_sigma", (est.bias_sigma, est.scale_factor_sigma,
                                                    est.misalignment_sigma))):
            target = getattr(msg, block)
            target.bias, target.scale_factor = b.tolist(), s.tolist()
            target.misalignment = m.ravel().tolist()
    gyro = estimates.get("gyro")
    if gyro is not None and gyro.g_sensitivity is not None:
        msg.gyro_g_sensitivity = gyro.g_sensitivity.ravel().tolist()
        msg.gyro_g_sensitivity_sigma = gyro.g_sensitivity_sigma.ravel().tolist()
    if table is not None:
        msg.table_non_orthogonality = [a * ARCSEC for a in table["non_orthogonality_arcsec"]]
        msg.table_non_orthogonality_sigma = [
            a * ARCSEC for a in table["non_orthogonality_sigma_arcsec"]]
    return msg
