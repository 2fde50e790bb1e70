"""The autopilot's mode machine: stable numbers, refusals with reasons."""

from __future__ import annotations

from cuv_hil.autopilot.modes import Mode, ModeInputs, mode_from_custom, transition


def test_custom_mode_numbers_are_stable():
    assert [(m.name, m.value) for m in Mode] == [
        ("DISARMED", 0), ("MANUAL", 1), ("DEPTH_HOLD", 2), ("POSITION_HOLD", 3), ("AUTO", 4), ("SURFACE", 5)
    ]
    assert mode_from_custom(3) is Mode.POSITION_HOLD and mode_from_custom(99) is None
    assert not Mode.DISARMED.armed and Mode.MANUAL.armed


def test_a_mode_without_its_inputs_is_refused_with_the_reason():
    # GIVEN heading and depth but no position estimate
    have = ModeInputs(heading=True, depth=True)
    # WHEN POSITION_HOLD is asked for, THEN it is refused, naming what is missing
    t = transition(Mode.MANUAL, Mode.POSITION_HOLD, have)
    assert not t.accepted and t.mode is Mode.MANUAL
    assert t.reason == "POSITION_HOLD refused: no position estimate"
    # AND DEPTH_HOLD, whose inputs are there, is accepted
    assert transition(Mode.MANUAL, Mode.DEPTH_HOLD, have) == transition(Mode.MANUAL, Mode.DEPTH_HOLD, have)
    assert transition(Mode.MANUAL, Mode.DEPTH_HOLD, have).mode is Mode.DEPTH_HOLD


def test_auto_names_every_missing_input():
    t = transition(Mode.DISARMED, Mode.AUTO, ModeInputs())
    assert t.reason == "AUTO refused: no depth estimate; no heading estimate; no position estimate; no mission loaded"


def test_manual_needs_a_pilot_or_a_profile_and_disarm_is_always_allowed():
    assert not transition(Mode.DISARMED, Mode.MANUAL, ModeInputs()).accepted
    assert transition(Mode.DISARMED, Mode.MANUAL, ModeInputs(manual_input=True)).mode is Mode.MANUAL
    assert transition(Mode.AUTO, Mode.DISARMED, ModeInputs()).mode is Mode.DISARMED
