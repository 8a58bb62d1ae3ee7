"""Which table requests and flow credits are taken in which state (issue 18, item 10): the
pure rules of turntable_node.request_rules and lab_env_node.credit_rules."""

from __future__ import annotations

import pytest

from lab_env_node.credit_rules import (
    AHEAD_OF_PRODUCTION,
    BACKWARDS,
    LOGGED_NAMES,
    NOT_PRODUCING,
    UNKNOWN_CONSUMER,
    CreditLog,
    Refusal,
    credit_refusal,
)
from turntable_node.request_rules import ACL_SERVER, RUNNING, WAITING, request_refusal, table_state

ENDED = "ended (end of stream after 400 samples)"


def test_the_table_state_is_acl_first_then_ended_then_started():
    assert table_state(True, ENDED, True) == ACL_SERVER  # ACL mode never serves services
    assert table_state(False, ENDED, True) == ENDED
    assert table_state(False, None, False) == WAITING
    assert table_state(False, None, True) == RUNNING


@pytest.mark.parametrize("request_", ["move", "spin", "stop", "status"])
@pytest.mark.parametrize("state", [WAITING, RUNNING])
def test_every_request_is_served_before_the_clock_runs_and_while_running(request_, state):
    # before the first batch a command takes effect at sample 0 (the calibration's first)
    assert request_refusal(request_, state) is None


@pytest.mark.parametrize("request_", ["move", "spin", "stop"])
def test_commands_are_refused_once_ended_in_the_drivers_wording(request_):
    assert request_refusal(request_, ENDED) == (
        "turntable_node is ended (end of stream after 400 samples) (not running): "
        "no table commands")
    assert request_refusal(request_, "stopping (signal 2)") == (
        "turntable_node is stopping (signal 2) (not running): no table commands")


def test_status_stays_answered_once_ended_but_nothing_is_served_over_acl():
    assert request_refusal("status", ENDED) is None
    for request_ in ("move", "spin", "stop", "status"):
        assert "over ACL" in request_refusal(request_, ACL_SERVER)
    assert "unknown request 'home'" in request_refusal("home", RUNNING)


def refusal(consumer="calibration_node", credit=500, processed=100, credits=None,
            produced=200, producing=True):
    return credit_refusal(consumer, credit, processed,
                          consumers=["calibration_node", "recorder_node"],
                          credits={"calibration_node": 300} if credits is None else credits,
                          produced=produced, producing=producing)


def test_a_credit_of_a_consumer_while_producing_forward_and_within_production_is_taken():
    assert refusal() is None
    assert refusal(credit=300) is None  # the same credit again: not backwards
    assert refusal(credits={}, credit=100, processed=0, produced=0) is None  # the first one
    assert refusal(processed=200) is None  # every produced sample processed


def test_each_bad_credit_is_refused_with_its_kind_and_reason():
    unknown = refusal(consumer="intruder")
    assert unknown.kind == UNKNOWN_CONSUMER
    assert "'intruder', not one of consumers = [calibration_node, recorder_node]" in (
        unknown.reason)
    assert refusal(producing=False).kind == NOT_PRODUCING
    back = refusal(credit=299)
    assert back.kind == BACKWARDS and "goes back from its credit 300" in back.reason
    ahead = refusal(credit=10**9 + 100, processed=10**9)
    assert ahead.kind == AHEAD_OF_PRODUCTION
    assert f"claims sample {10**9} processed, but only 200 samples" in ahead.reason
    assert refusal(processed=201).kind == AHEAD_OF_PRODUCTION  # one past the last produced


def test_the_log_names_each_consumer_once_then_at_most_once_per_period():
    log = CreditLog(log_period_s=10.0)
    bad = Refusal(BACKWARDS, "credit 1 from calibration_node goes back")
    assert log.refused("calibration_node", bad, 0.0) == bad.reason
    assert log.refused("calibration_node", bad, 5.0) is None
    assert log.refused("calibration_node", bad, 9.9) is None
    assert log.refused("calibration_node", bad, 10.0) == (
        bad.reason + " (2 more refused since the last line)")
    assert log.refused("recorder_node", bad, 10.5) == bad.reason  # its own first line
    assert log.counts[BACKWARDS] == 5 and log.total == 5
    assert log.last_reason == bad.reason


def test_expected_late_credits_are_counted_only_and_a_flood_of_names_is_bounded():
    log = CreditLog()
    late = Refusal(NOT_PRODUCING, "after the end")
    assert log.refused("calibration_node", late, 0.0) is None
    assert log.counts[NOT_PRODUCING] == 1 and log.total == 0 and log.last_reason == ""
    lines = [log.refused(f"intruder{i}", Refusal(UNKNOWN_CONSUMER, f"from intruder{i}"), 0.0)
             for i in range(100)]
    logged = [line for line in lines if line]
    assert len(logged) == LOGGED_NAMES + 1  # one line each, then one saying the rest is not
    assert "counted (/diagnostics), not logged" in logged[-1]
    assert log.counts[UNKNOWN_CONSUMER] == 100
