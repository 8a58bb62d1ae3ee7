"""Parameters of turntable_node (pure: the runner validates scenarios with it too).

Limits of the AC3350 marked ASSUMED are placeholders of the right order, not datasheet
values; payload 16 kg and the 0.4 m x 0.4 m free space at the inner gimbal are from the paper
(section 3). The error models (true-lab survey extras, gimbal non-orthogonality and wobble,
per-axis resolver / tracking / rate-stability errors) are all off by default, so the ideal
scenario is bit-identical to the ideal table; angles in arcsec or deg, rates in ppm at this
boundary (turntable_node.config converts them to SI).

`hardware.*` (off by default, wall time only) makes /joint_states and the services behave
like a real table driver's: see turntable_node.hardware. `acl_server.*` (off by default, wall
time only, not with hardware.*) serves the table over ACL like its ACUTROL3000 controller
instead: see turntable_node.acl_params.
"""

from typing import Any

from labtwin import schema_entries as entries
from labtwin.gimbals import NAMES as AXES
from labtwin.params import Param, ParameterError, check_mode_block
from turntable_node.config import build, unbalance

SCHEMA = {
    "batch_topic_depth": entries.batch_topic_depth("the batched streams"),
    "sample_topic_depth": entries.sample_topic_depth("/joint_states"),
    "wall_batch_size": Param("int", 40, "samples per step in wall-clock mode", 1, 10000),
    "max_rate_deg_s": Param("float[]", [1000.0, 1000.0, 1000.0],
                            "rate limit per axis outer, middle, inner (deg/s; ASSUMED)",
                            0.0, 1e5, length=3),
    "max_accel_deg_s2": Param("float[]", [500.0, 500.0, 500.0],
                              "acceleration limit per axis (deg/s^2; ASSUMED)", 1e-3, 1e6,
                              length=3),
    "max_payload_kg": Param("float", 16.0, "payload limit of the AC3350 (paper: 16 kg)",
                            0.0, 1000.0),
    "free_space_m": Param("float", 0.4, "free space at the inner gimbal, square side (m)",
                          0.0, 10.0),
    "lab.latitude_deg": Param("float", 48.26675, "true geodetic latitude (deg)", -90.0, 90.0),
    "lab.gravity": Param("float", 9.80745, "true local gravity (m/s^2)", 9.7, 9.9),
    "uut.mass_kg": Param("float", 1.0, "UUT + adapter mass (kg)", 0.0, 1000.0),
    "uut.mount_rpy_deg": Param("float[]", [0.0, 0.0, 0.0],
                               "UUT orientation in the inner gimbal frame: roll, pitch, yaw (deg)",
                               -360.0, 360.0, length=3),
    "uut.lever_arm_m": Param("float[]", [0.0, 0.0, 0.0],
                             "UUT centre of gravity in the inner gimbal frame r_t1 (m)",
                             -1.0, 1.0, length=3),
    "lab.deflection_arcsec": Param("float[]", [0.0, 0.0],
                                   "true deflection of the vertical xi, eta (arcsec; paper "
                                   "EGM2008: -2.70, -0.97)", -600.0, 600.0, length=2),
    "lab.levelling_error_arcsec": Param("float[]", [0.0, 0.0],
                                        "true tilt of the table base from the gravity-levelled "
                                        "frame, about E and N (arcsec; spirit level ~1)",
                                        -2000.0, 2000.0, length=2),
    "lab.north_error_arcsec": Param("float", 0.0, "true rotation of the table base about the "
                                    "plumb line, counter-clockwise from above (arcsec)",
                                    -3600.0, 3600.0),
    "table.center_height_m": Param("float", 1.0, "centre of rotation above the foundation's "
                                   "mount point (m; ASSUMED)", 0.0, 10.0),
    "gimbals.non_orthogonality_arcsec": Param(
        "float[]", [0.0, 0.0, 0.0], "axis non-orthogonality outer-middle, middle-inner, "
        "inner-outer (arcsec; typ. < 5)", -2000.0, 2000.0, length=3),
}



def _harmonics(prefix: str, orders: str, lowest: int, amplitude: tuple[str, str, float],
               phases: str) -> dict[str, Param]:
    """A harmonic series of the axis angle: its integer orders (>= lowest), an amplitude
    list (name, description, +- limit) and a phase list (deg), one entry per order."""
    name, description, limit = amplitude
    return {
        prefix + "orders": Param("float[]", [], f"{orders} (integers >= {lowest})",
                                 float(lowest), 1000.0),
        prefix + name: Param("float[]", [], description, -limit, limit),
        prefix + "phase_deg": Param("float[]", [], f"{phases} (deg)", -360.0, 360.0),
    }


def _axis_params(axis: str) -> dict[str, Param]:
    """Wobble and servo imperfections of one axis (lists: one entry per harmonic order)."""
    w, r = f"gimbals.{axis}.wobble.", f"imperfections.{axis}."
    return {
        **_harmonics(w, f"{axis} wobble harmonic orders", 0, (
            "amplitude_arcsec", f"{axis} wobble tilt amplitudes, a (u, v) pair per order "
            "(arcsec)", 2000.0), f"{axis} wobble phases, a (u, v) pair per order"),
        **_harmonics(r + "resolver.", f"{axis} resolver error harmonic orders", 0, (
            "amplitude_arcsec", f"{axis} resolver harmonic amplitudes (arcsec)", 200.0),
            f"{axis} resolver harmonic phases"),
        r + "resolver.noise_arcsec": Param("float", 0.0, f"{axis} resolver white noise, 1 sigma "
                                           "(arcsec)", 0.0, 200.0),
        r + "resolver.resolution_arcsec": Param("float", 0.0, f"{axis} resolver quantum "
                                                "(arcsec; 0 = none)", 0.0, 2000.0),
        r + "resolver.seed": entries.own_seed(f"{axis} resolver noise seed"),
        r + "tracking.rms_arcsec": Param("float", 0.0, f"{axis} controller tracking error RMS "
                                         "(arcsec)", 0.0, 200.0),
        r + "tracking.bandwidth_hz": Param("float", 1.0, f"{axis} tracking error bandwidth (Hz)",
                                           1e-6, 1e4),
        r + "tracking.seed": entries.own_seed(f"{axis} tracking error seed"),
        **_harmonics(r + "rate.", f"{axis} rate ripple harmonic orders of the angle", 1, (
            "ripple_ppm", f"{axis} relative rate ripple amplitudes (ppm)", 1e4),
            f"{axis} rate ripple phases"),
        r + "rate.mean_error_ppm": Param("float", 0.0, f"{axis} mean rate error (ppm; spec: "
                                         "turn average < 2)", -1000.0, 1000.0),
    }


SCHEMA.update({name: spec for axis in AXES for name, spec in _axis_params(axis).items()})

# The acentric UUT's load on a compliant table (issue 17; turntable_node.unbalance.
# Unbalance): the UUT of mass uut.mass_kg at uut.lever_arm_m. Values per axis outer, middle,
# inner; every default ASSUMED for an AC3350-class table, not from a data sheet.
SCHEMA.update({
    "acentric.enabled": Param("bool", False, "the unbalance of an acentric UUT loads the "
                              "servos and bearings (issue 17)"),
    "acentric.servo": Param("bool", True, "mechanism a: the servos' angle error under the "
                            "unbalance torque (seen by the resolver) and the structural twist "
                            "(unseen)"),
    "acentric.bearing": Param("bool", True, "mechanism b: the bearings' elastic tilt under "
                              "the unbalance moment (unseen)"),
    "acentric.inertia_kgm2": Param("float[]", [8.0, 3.0, 0.8], "axis inertia J with the "
                                   "payload (kg m^2; ASSUMED)", 1e-3, 1e4, length=3),
    "acentric.servo_bandwidth_hz": Param("float[]", [10.0, 15.0, 20.0], "position-loop "
                                         "bandwidth: K_servo = J (2 pi f)^2 (Hz; ASSUMED)",
                                         1e-2, 1e4, length=3),
    "acentric.structural_mode_hz": Param("float[]", [60.0, 80.0, 100.0], "first torsional "
                                         "mode between resolver and payload: K_struct = J "
                                         "(2 pi f)^2 (Hz; 0 = rigid; ASSUMED)", 0.0, 1e5,
                                         length=3),
    "acentric.tilt_stiffness_nm_rad": Param("float[]", [1.0e7, 1.0e7, 5.0e6], "bearing tilt "
                                            "stiffness (N m/rad; 0 = rigid; ASSUMED from "
                                            "precision-bearing catalogues)", 0.0, 1e12,
                                            length=3),
    "acentric.bearing_offset_m": Param("float[]", [-0.8, 0.0, -0.15], "bearing centre along "
                                       "each axis from the centre of rotation (m; ASSUMED)",
                                       -10.0, 10.0, length=3),
})

HARDWARE = {
    "hardware.enabled": entries.hardware_switch("table driver", "/joint_states on their own "
                                                "timer, host-clock stamps"),
    "hardware.joint_rate_hz": entries.hardware_rate_hz(100.0, "rate of /joint_states in "
                                                       "hardware mode (Hz; a driver polling the "
                                                       "controller)"),
    "hardware.qos": entries.hardware_qos("/joint_states"),
    "hardware.drop_probability": entries.hardware_drops("joint-state"),
    "hardware.seed": entries.own_seed("seed of the drops"),
    "hardware.answer_delay_s": Param("float", 0.0, "wall time before the /turntable/* "
                                     "services answer; the command acts at once (s)", 0.0, 30.0),
}
SCHEMA.update(HARDWARE)


def check_hardware(values: dict[str, Any]) -> None:
    """Hardware mode at wall time only; hardware.* values without it refused
    (labtwin.params.check_mode_block)."""
    check_mode_block("turntable_node", values, HARDWARE, "hardware.enabled", "table")


ACL_SERVER = {
    "acl_server.enabled": Param("bool", False, "serve the table over ACL on TCP 127.0.0.1 as "
                                "its ACUTROL3000 would (wall time only): no /turntable/* "
                                "services and no /joint_states, an ACL driver provides them"),
    "acl_server.port": Param("int", 9878, "TCP port of the ACL server (0 = ephemeral; "
                             "reference: 9878)", 0, 65535),
    "acl_server.axis_map": Param("int[]", [1, 2, 3], "ACL axis numbers of the outer, middle "
                                 "and inner gimbal (ASSUMED numbering)", 1, 3, length=3),
    "acl_server.mode_reply": Param("str", "letter", ":MODE? answers a letter P/R/O (the "
                                   "manual) or a word Position/Rate/Off (the public driver's "
                                   "firmware)", choices=("letter", "word")),
    "acl_server.reply_delay_s": Param("float", 0.0, "wall time before each ACL reply (a slow "
                                      "controller); commands act on arrival (s)", 0.0, 30.0),
}
SCHEMA.update(ACL_SERVER)


def check_acl_server(values: dict[str, Any]) -> None:
    """ACL mode at wall time only, never with hardware.enabled (both would stand in for the
    driver), acl_server.* values without it refused, the axis numbers a permutation."""
    if values["acl_server.enabled"] and values["hardware.enabled"]:
        raise ParameterError("turntable_node.acl_server.enabled = true and hardware.enabled = "
                             "true exclude each other (in ACL mode the ACL driver publishes "
                             "/joint_states and serves /turntable/*): enable one of them")
    check_mode_block("turntable_node", values, ACL_SERVER, "acl_server.enabled",
                     "table controller")
    axis_map = list(values["acl_server.axis_map"])
    if sorted(axis_map) != [1, 2, 3]:
        raise ParameterError(f"turntable_node.acl_server.axis_map = {axis_map}: expected the "
                             "axis numbers 1, 2, 3 once each (outer, middle, inner)")


def check_payload(values: dict[str, Any]) -> None:
    """The UUT within the AC3350's payload and its free space (paper section 3): the node
    and the runner (validate_extra) both call this, so no graph starts that the node refuses."""
    mass, limit = values["uut.mass_kg"], values["max_payload_kg"]
    if mass > limit:
        raise ParameterError(f"turntable_node.uut.mass_kg = {mass} exceeds the table's "
                             f"payload limit max_payload_kg = {limit}")
    half = values["free_space_m"] / 2
    arm = list(values["uut.lever_arm_m"])
    if any(abs(r) > half for r in arm):
        raise ParameterError(f"turntable_node.uut.lever_arm_m = {arm} lies outside the free "
                             f"space of +/-{half} m (free_space_m = {values['free_space_m']})")


def validate_extra(values: dict[str, Any]) -> None:
    """Cross-parameter checks (list lengths, integer orders, model limits, payload): builds
    the models once so the runner refuses what the node would refuse."""
    check_payload(values)
    build(values)
    unbalance(values)
    check_hardware(values)
    check_acl_server(values)
