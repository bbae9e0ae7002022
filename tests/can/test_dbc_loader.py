"""The DBC loader: opendbc's quirks repaired (each repair logged), an unrepairable DBC named
with its file and line."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from vehicle_stack.can.dbc_loader import load_dbc, repair_dbc_text
from vehicle_stack.can.profile import PROFILE_DIR
from vehicle_stack.errors import InputError


def test_hyundai_dbc_is_repaired_and_each_repair_logged(caplog) -> None:
    path = PROFILE_DIR.parent / "opendbc" / "hyundai_can_generated.dbc"
    with caplog.at_level(logging.INFO, logger="vehicle_stack.can.dbc_loader"):
        db = load_dbc(path)
    assert db.get_message_by_name("WHL_SPD11").frame_id == 0x386
    notes = [r.getMessage() for r in caplog.records]
    assert any(":1659: message comment without BO_" in n for n in notes)


def test_repairs_of_the_other_opendbc_quirks() -> None:
    text = (
        'BO_ 13274 HUD: 8 XXX\n SG_ A : 0|8@1+ (.25,0) [0|1] "" XXX\n'
        'CM_ SG_ 304 "comment without a signal";\nVAL_ 13274 NOPE 0 "x" ;\n'
    )
    fixed, notes = repair_dbc_text(text, "x.dbc")
    assert f"BO_ {13274 | 0x80000000} HUD" in fixed
    assert "(0.25,0)" in fixed and "CM_ SG_" not in fixed and "VAL_" not in fixed
    assert len(notes) == 4


def test_unrepairable_dbc_names_the_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.dbc"
    bad.write_text('VERSION ""\n\nBO_ 100 M: 8 X\n SG_ A : zero|8@1+ (1,0) [0|1] "" X\n')
    with pytest.raises(InputError, match=r"bad\.dbc.*line 4"):
        load_dbc(bad)
