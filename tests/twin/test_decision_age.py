"""A what-if answer says how old its snapshot is; a decision from a what-if older than 1 s is
marked stale."""

from __future__ import annotations

from pytest import approx

from xrdt.twin.decision import CURRENT_S, decision_msg, whatif_msg
from xrdt.twin.protocol_doc import example_whatif


def test_the_answer_carries_its_age_and_the_decision_turns_stale_after_a_second():
    t = 1000.0
    res = example_whatif(t)
    assert whatif_msg(res)["age"] == 0.0 and whatif_msg(res, t + 0.8)["age"] == approx(0.8)
    fresh = decision_msg(res, "yield", False, t + 0.5)
    assert fresh["current"] is True and fresh["age"] == approx(0.5)
    assert not fresh["reasons"]["text"].startswith("stale")
    late = decision_msg(res, "yield", False, t + CURRENT_S + 1.5)
    assert late["current"] is False and late["age"] == approx(2.5)
    assert late["reasons"]["text"].startswith("stale (a what-if of 2.5 s ago): yield (rank")
    none = decision_msg(None, "yield", False, t)
    assert none["current"] is False and none["age"] == -1.0
