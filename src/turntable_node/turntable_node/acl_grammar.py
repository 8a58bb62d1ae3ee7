"""The ACL grammar of the ACUTROL3000 emulator: the dialect's constants, the command tree, the
number formats and the parsing of program messages (headers, short forms, arguments).

Pure: no state, no I/O. Facts: the ACL reference (shared/reference/acutrol3000-acl.md).
Everything it does not state is the dialect's (docs/acl-dialect.md) and marked `# ASSUMED`
in the constants below: the one place to change for a real controller's manual.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable

# --- the dialect: every ASSUMED item of docs/acl-dialect.md, in one place ----------
HOST = "127.0.0.1"  # the emulator's only address: it has no access control
DEFAULT_PORT = 9878  # reference: the controller's real-time computer listens on 9878
TERMINATOR = "\n"  # ASSUMED framing: one program message per line ("\r\n" accepted)
REPLY_SEPARATOR = ";"  # reference: several queries in one message answer ';'-separated
UNKNOWN_QUERY_SLOT = ""  # ASSUMED: an unknown or refused query answers an empty slot
DEFAULT_AXIS_MAP = {"outer": 1, "middle": 2, "inner": 3}  # ASSUMED AC3350 axis numbering

ESR_PROFILES_COMPLETE = 8  # reference: bit 3, all motion profiles complete
ESR_PARAMETER = 16  # ASSUMED: bit 4, parameter out of range
ESR_BAD_MESSAGE = 32  # ASSUMED: bit 5, bad device dependent message
STB_SYSTEM_FAULT = 1  # reference: bit 0, system interlocks
STB_AXIS_FAULT = 2  # reference: bit 1, axis processes
STB_ERROR_QUEUE = 128  # reference: bit 7, error message queue (a summary, not latched)

NO_ERROR, PARAMETER, BAD_MESSAGE = 0, 101, 102  # ASSUMED error codes ...
NOT_SERVOING, AXIS_FAULT, SYSTEM_FAULT = 201, 202, 301  # ... (contract)
ERROR_TEXTS = {  # ASSUMED: `:QUERY:ERROR? <code>` answers these
    NO_ERROR: "No error",
    PARAMETER: "Parameter out of range",
    BAD_MESSAGE: "Bad device dependent message",
    NOT_SERVOING: "Axis not servoing (interlock open)",
    AXIS_FAULT: "Axis interlock fault",
    SYSTEM_FAULT: "System interlock fault",
}
ERROR_QUEUE_DEPTH = 32  # ASSUMED: the oldest entries are dropped beyond this

IDN = "ACUTRONIC,ACUTROL3000 labtwin emulator,0,{version}"  # contract
MODE_LETTERS = {"position": "P", "rate": "R", "off": "O"}  # the manual's mode replies
MODE_WORDS = {"position": "Position", "rate": "Rate", "off": "Off"}  # the public driver's
INTERLOCK_WORDS = {"closed": "Closed", "open": "Open", "fault": "Fault"}
# ASSUMED: every stop (:MODE:OFF, :INTERLOCK:OPEN, a trip) brakes at the acceleration limit
# of the mode the axis last servoed in (Position or Rate); limits are per mode P and R.
LIMIT_MODES = ("position", "rate")
# ASSUMED: :LIMIT:* settings need no closed interlock (configuration before power-up); mode
# and demand commands do (contract: error 201); a message with no query gets no reply.

# The command tree: word -> (command handler, query handler, children); handlers are
# AclController method names. Short forms are unique prefixes at each level.
Tree = dict[str, tuple[str | None, str | None, "Tree"]]
Entry = tuple[str | None, str | None, Tree]
TREE: Tree = {
    "DEMAND": (None, None, {"POSITION": ("_demand_position", None, {}),
                            "RATE": ("_demand_rate", None, {})}),
    "MODE": ("_mode", "_mode_query", {"POSITION": ("_mode_position", None, {}),
                                      "RATE": ("_mode_rate", None, {}),
                                      "OFF": ("_mode_off", None, {})}),
    "INTERLOCK": (None, "_interlock_query", {"RESET": ("_interlock_reset", None, {}),
                                             "CLOSE": ("_interlock_close", None, {}),
                                             "OPEN": ("_interlock_open", None, {})}),
    "READ": (None, None, {"POSITION": (None, "_read_position", {}),
                          "RATE": (None, "_read_rate", {}),
                          "ACCELERATION": (None, "_read_acceleration", {}),
                          "SVECTOR": (None, "_read_svector", {})}),
    "LIMIT": (None, None, {"RATE": ("_limit_rate", "_limit_rate_query", {}),
                           "ACCELERATION": ("_limit_accel", "_limit_accel_query", {}),
                           "ABSOLUTE": (None, "_limit_absolute_query", {})}),
    "QUERY": (None, None, {"SYSTEM": (None, "_query_system", {}),
                           "ERROR": (None, "_query_error", {})}),
}
COMMON = {"*IDN?": "_common_idn", "*ESR?": "_common_esr", "*STB?": "_common_stb",
          "*CLS": "_common_cls"}  # IEEE-488.2

_WORD = re.compile(r"[A-Z][A-Z0-9_]*")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_UNSIGNED = re.compile(r"\+?\d+")  # an axis number or an error code
_SPLIT = re.compile(r"(\S+)\s*(.*)", re.DOTALL)  # header, then its arguments


class Refused(Exception):
    """A command refused: its ESR bit, error code and queued text (naming value and limit)."""

    def __init__(self, code: int, text: str, bit: int = ESR_PARAMETER) -> None:
        super().__init__(text)
        self.code, self.text, self.bit = code, text, bit


# --- numbers and texts ----------------------------------------------------------------------
def reply_number(x: float) -> str:
    """A reply number: the shortest text that reads back to the same double (never -0)."""
    return repr(float(x) + 0.0)


def text_number(x: float) -> str:
    """A number in an error text."""
    return f"{x:g}"


def deg360(rad: float) -> float:
    """An angle in degrees in [0, 360) (ASSUMED reply range; -1e-17 % 360 is 360.0)."""
    deg = math.degrees(rad) % 360.0
    return 0.0 if deg >= 360.0 else deg + 0.0


def deg_from_rad(limit: float) -> float:
    """A servo limit (rad) in degrees to 12 digits: the degrees it was made from."""
    return float(f"{math.degrees(limit):.12g}")


def clean_text(text: str) -> str:
    """An error text that cannot break the reply: no quotes, ';' or line ends."""
    return text.replace('"', "'").replace(";", ",").replace("\r", " ").replace("\n", " ")


# --- program messages -----------------------------------------------------------------------
def split_element(element: str) -> tuple[str, list[str], bool]:
    """One command or query: its header (upper case), its arguments, whether it is a query."""
    header, rest = _SPLIT.fullmatch(element).groups()  # type: ignore[union-attr]
    header, rest = header.upper(), rest.strip()
    args = [a.strip() for a in rest.split(",")] if rest else []
    return header, args, header.endswith("?")


def resolve(header: str, path: list[str]) -> tuple[list[str], Entry] | Refused | None:
    """Canonical words and the tree entry of a header relative to `path`; None if
    unknown; Refused (bit 5) if malformed or ambiguous."""
    body = header[1:] if header.startswith(":") else header
    body = body[:-1] if body.endswith("?") else body
    words = body.split(":")
    if not all(_WORD.fullmatch(w) for w in words):
        return Refused(BAD_MESSAGE, f"header '{header}' is malformed: expected "
                       "[:]WORD[:WORD...][?]", ESR_BAD_MESSAGE)
    level = TREE
    for word in path:
        level = level[word][2]
    canonical: list[str] = list(path)
    entry = None
    for word in words:
        if word in level:
            match = [word]
        else:
            match = [k for k in level if k.startswith(word)]
        if not match:
            return None
        if len(match) > 1:
            return Refused(BAD_MESSAGE, f"header '{header}': '{word}' is ambiguous "
                           f"({', '.join(sorted(match))})", ESR_BAD_MESSAGE)
        canonical.append(match[0])
        entry = level[match[0]]
        level = entry[2]
    assert entry is not None
    return canonical, entry


def wrong_form(header: str, long: str, entry: Entry) -> Refused:
    """A known header in the form it does not have (a query as a command, or the reverse)."""
    command, query, _ = entry
    forms = "a query only: add '?'" if query else "a command only: no '?'"
    if command is None and query is None:
        forms = "a subsystem, not a command"
    return Refused(BAD_MESSAGE, f"header '{header}' ({long}) is {forms}", ESR_BAD_MESSAGE)


# --- arguments ------------------------------------------------------------------------------
def check_nargs(long: str, args: list[str], *names: str) -> None:
    if len(args) != len(names):
        want = ",".join(names) if names else "no arguments"
        got = ",".join(args) if args else "none"
        raise Refused(PARAMETER, f"{long} takes {len(names)} argument(s) ({want}), "
                      f"got {len(args)} ({got})")


def parse_axes(long: str, text: str, numbers: list[int], allow_all: bool = True) -> list[int]:
    """The axis numbers an argument names: one of `numbers` (sorted), or ALL of them."""
    if text.upper() == "ALL":
        if not allow_all:
            raise Refused(PARAMETER, f"{long} takes one axis number "
                          f"{numbers[0]}..{numbers[-1]}: ALL is for commands only")
        return list(numbers)
    if not _UNSIGNED.fullmatch(text) or int(text) not in numbers:
        raise Refused(PARAMETER, f"{long}: axis '{text}' is out of range: expected "
                      f"{numbers[0]}..{numbers[-1]}" + (" or ALL" if allow_all else ""))
    return [int(text)]


def parse_number(long: str, text: str, what: str, unit: str) -> float:
    if not _NUMBER.fullmatch(text):
        raise Refused(PARAMETER, f"{long}: {what} '{text}' is not a number ({unit})")
    value = float(text)
    if not math.isfinite(value):
        raise Refused(PARAMETER, f"{long}: {what} {text} is not finite ({unit})")
    return value


def _mode(long: str, text: str, modes: Iterable[str], refusal: str) -> str:
    """The one of `modes` that a non-empty `text` begins (any case); else Refused
    `<long>: mode '<text>' <refusal>`."""
    word = text.upper()
    match = [m for m in modes if word and m.upper().startswith(word)]
    if len(match) != 1:
        raise Refused(PARAMETER, f"{long}: mode '{text}' {refusal}")
    return match[0]


def parse_limit_mode(long: str, text: str) -> str:
    """The mode whose limits an argument names (a prefix of Position or Rate)."""
    return _mode(long, text, LIMIT_MODES, "has no limits: expected P (Position) or R (Rate)")


def parse_mode(long: str, text: str) -> str:
    """The mode a `:MODE n,<mode>` argument names (a prefix of Position, Rate or Off)."""
    return _mode(long, text, MODE_WORDS, "is unknown: expected Position, Rate or Off")


def parse_error_code(long: str, text: str) -> int:
    """The code of `:QUERY:ERROR? <code>`: one of ERROR_TEXTS."""
    if not _UNSIGNED.fullmatch(text) or int(text) not in ERROR_TEXTS:
        raise Refused(PARAMETER, f"{long}: error code '{text}' is unknown: expected "
                      f"one of {', '.join(map(str, ERROR_TEXTS))}")
    return int(text)
