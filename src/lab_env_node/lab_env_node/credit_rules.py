"""Which flow credits lab_env_node accepts (issue 18, item 10), apart from rclpy.

Any process on the ROS domain can publish on /flow_credit (docs/security.md). A credit
moves production, so only a credit of a configured consumer, while producing, that does not
go back and does not claim samples never produced is taken; every other one is refused,
counted (the node's /diagnostics) and logged: the first refusal of each consumer at once,
later ones at most once per `log_period_s` (a flood must not flood the log). The window
check against the batch history stays in the node (schema.window_history_error: a
misconfigured window ends the run with exit 2, as the runner would have refused it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

# Refusal kinds, in the order they are checked; NOT_PRODUCING is expected (consumers keep
# granting while they drain the last samples after the end of stream): counted, not logged.
UNKNOWN_CONSUMER = "unknown_consumer"
NOT_PRODUCING = "not_producing"
BACKWARDS = "backwards"
AHEAD_OF_PRODUCTION = "ahead_of_production"
KINDS = (UNKNOWN_CONSUMER, NOT_PRODUCING, BACKWARDS, AHEAD_OF_PRODUCTION)
LOGGED_NAMES = 8  # distinct consumer names whose refusals are logged; the rest only counted


@dataclass(frozen=True)
class Refusal:
    kind: str
    reason: str


def credit_refusal(consumer: str, credit: int, processed: int, *, consumers: Sequence[str],
                   credits: Mapping[str, int], produced: int, producing: bool
                   ) -> Refusal | None:
    """Why a FlowCredit is refused; None if it may be taken. `credits`: each consumer's
    credit taken so far; `produced`: samples published (the next index)."""
    if consumer not in consumers:
        return Refusal(UNKNOWN_CONSUMER, f"credit {credit} from '{consumer}', not one of "
                       f"consumers = [{', '.join(consumers)}]: ignored")
    if not producing:
        return Refusal(NOT_PRODUCING, f"credit {credit} from {consumer} after production "
                       "ended or while stopping: ignored")
    before = credits.get(consumer)
    if before is not None and credit < before:
        return Refusal(BACKWARDS, f"credit {credit} from {consumer} goes back from its "
                       f"credit {before} already taken: ignored (a credit never goes back)")
    if processed > produced:
        return Refusal(AHEAD_OF_PRODUCTION, f"credit {credit} from {consumer} claims sample "
                       f"{processed} processed, but only {produced} samples have been "
                       "produced: ignored")
    return None


class CreditLog:
    """Counts refusals per kind and decides which to log: per consumer name the first at
    once, then at most one per `log_period_s` (naming how many were refused meanwhile);
    names beyond the first LOGGED_NAMES are counted only, with one line saying so."""

    def __init__(self, log_period_s: float = 10.0) -> None:
        self.period = log_period_s
        self.counts = dict.fromkeys(KINDS, 0)
        self.last_reason = ""
        self._names: dict[str, tuple[float, int]] = {}  # name -> (last logged at, unlogged)
        self._overflow_told = False

    def refused(self, consumer: str, refusal: Refusal, now: float) -> str | None:
        """Count `refusal` (at monotonic time `now`, s); the line to log, or None."""
        self.counts[refusal.kind] += 1
        if refusal.kind == NOT_PRODUCING:
            return None
        self.last_reason = refusal.reason
        if consumer not in self._names:
            if len(self._names) >= LOGGED_NAMES:
                if self._overflow_told:
                    return None
                self._overflow_told = True
                return (f"{refusal.reason}; refused credits of more than {LOGGED_NAMES} "
                        "consumer names: the further ones are counted (/diagnostics), "
                        "not logged")
            self._names[consumer] = (now, 0)
            return refusal.reason
        logged_at, unlogged = self._names[consumer]
        if now - logged_at < self.period:
            self._names[consumer] = (logged_at, unlogged + 1)
            return None
        self._names[consumer] = (now, 0)
        more = f" ({unlogged} more refused since the last line)" if unlogged else ""
        return refusal.reason + more

    @property
    def total(self) -> int:
        """Refusals that were not expected (all but NOT_PRODUCING)."""
        return sum(n for kind, n in self.counts.items() if kind != NOT_PRODUCING)
