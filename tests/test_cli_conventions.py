"""Command-line conventions: validated choices before any data is read, an unreachable scheduler in one line,
distinct exit codes (0 ok, 2 bad input, 3 incomplete data, 4 a section failed), -q and --log-level."""
import time

import pytest
import typer
from typer.testing import CliRunner

from crustflow.cli import _report_process, app
from crustflow.errors import ExitCode
from tests.builders import age, build_cruise

runner = CliRunner()


def test_search_is_a_choice_checked_before_any_data_is_read(tmp_path):
    result = runner.invoke(app, ["train", "--store", str(tmp_path / "none.zarr"), "--dive", "D", "--search", "fast"])
    assert result.exit_code == 2 and "fast" in result.output and "quick" in result.output
    assert "not a crustflow store" not in result.output


def test_unreachable_scheduler_fails_in_one_line_within_10_s(tmp_path):
    started = time.monotonic()
    result = runner.invoke(app, ["process", "--store", str(tmp_path / "none.zarr"), "--scheduler", "tcp://127.0.0.1:9"])
    assert time.monotonic() - started < 10.5
    assert result.exit_code == 2 and "no dask scheduler answers there" in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_quarantined_files_give_exit_code_3_and_quiet_prints_nothing(tmp_path):
    cruise = build_cruise(tmp_path / "in")
    (cruise / "D01" / "pings" / "pings_000.nc").write_bytes(b"not netcdf")
    age(cruise)
    result = CliRunner().invoke(app, ["-q", "ingest", str(cruise), "--store", str(tmp_path / "s.zarr")])
    assert result.exit_code == ExitCode.INCOMPLETE == 3
    assert result.stdout == "" and "quarantined" in result.stderr


def test_summary_of_an_unprocessed_store_is_incomplete_data(tmp_path):
    cruise = build_cruise(tmp_path / "in")
    assert runner.invoke(app, ["ingest", str(cruise), "--store", str(tmp_path / "s.zarr")]).exit_code == 0
    result = runner.invoke(app, ["summary", "--store", str(tmp_path / "s.zarr")])
    assert result.exit_code == 3 and "dive 'D01' is not processed yet; run `crustflow process`" in result.output


def test_a_failed_section_exits_4():
    with pytest.raises(typer.Exit) as stopped:
        _report_process({"sections": 1, "counts": {"done": 2, "skipped": 0, "failed": 1},
                         "failures": [{"dive": "D01", "section": 0, "stage": "acoustic", "error": "bad ping file"}]})
    assert stopped.value.exit_code == ExitCode.SECTION_FAILED == 4


def test_log_level_is_a_choice():
    result = runner.invoke(app, ["--log-level", "LOUD", "status", "--help"])
    assert result.exit_code == 2 and "LOUD" in result.output
    assert runner.invoke(app, ["--log-level", "debug", "status", "--help"]).exit_code == 0


def test_an_export_of_several_dives_lists_an_entry_every_dive_shares_once():
    from crustflow.products.summary import dives_state as _export_facts

    bias = {"dive": None, "what": "samples.csv", "reason": "significant sample bias", "applies_to": "every dive"}
    own = {"dive": "D02", "section": 3, "what": "section", "reason": "failed"}
    facts = _export_facts([{"complete": False, "missing": [bias]}, {"complete": False, "missing": [bias, own]}])
    assert facts == {"complete": False, "missing": [bias, own]}
