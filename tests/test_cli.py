"""The ``fml-drake`` command line as a user meets it: version, help, defaults, errors, Drake's log lines."""

import argparse
import os
import re
import subprocess
import sys

import pytest

import fml_drake
from fml_drake import cli

ENVIRONMENT = dict(os.environ, MPLBACKEND="Agg", RERUN_ANALYTICS="false", DRAKE_ALLOW_NETWORK="meshcat")


def _run(*arguments, timeout=120):
    return subprocess.run([sys.executable, *arguments], capture_output=True, text=True, timeout=timeout,
                          env=ENVIRONMENT)


def test_version_from_the_command_and_from_python_minus_m():
    for arguments in (["-m", "fml_drake", "--version"], ["-c", "from fml_drake.cli import main; main()", "--version"]):
        result = _run(*arguments)
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip() == f"fml-drake {fml_drake.__version__}"


def test_top_level_help_imports_no_subcommand():
    probe = ("import sys\nfrom fml_drake.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
             "print('HEAVY', sorted(m for m in ('pydrake', 'matplotlib', 'fml_drake.systems', 'fml_drake.lasa_cli', "
             "'scipy') if m in sys.modules))")
    result = _run("-c", probe)
    assert result.returncode == 0, result.stderr
    for name in cli.SUBCOMMANDS:
        assert name in result.stdout
    assert "HEAVY []" in result.stdout


def _subparser(name):
    parser = cli.build_parser([name])
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices[name]


@pytest.mark.parametrize("name", sorted(cli.SUBCOMMANDS))
def test_every_option_shows_its_default_in_help(name):
    sub = _subparser(name)
    if sub.get_default("_missing"):
        pytest.skip(sub.get_default("_missing"))
    text = re.sub(r"\s+", " ", sub.format_help())
    for action in sub._actions:
        if not action.option_strings or action.default in (None, False, argparse.SUPPRESS) or action.help is None:
            continue
        formatted = re.sub(r"\s+", " ", sub.formatter_class("x")._get_help_string(action))
        assert "default" in formatted, (name, action.option_strings)
        assert formatted.split(" (default")[0].strip()[:30] in text


@pytest.mark.parametrize("name, folder", [("loop", "out/loop"), ("experiment", "out/experiment")])
def test_output_defaults_to_out_slash_command(name, folder):
    sub = _subparser(name)
    assert sub.get_default("out") == folder


def test_loop_help_names_every_shipped_scenario():
    from fml_drake.models import scenario_names

    text = re.sub(r"\s+", " ", _subparser("loop").format_help())
    assert scenario_names() and all(name in text for name in scenario_names())
    assert "box_appears_mid_motion" in text


def test_experiment_help_states_the_core_margin_the_code_uses():
    from fml_drake.systems.runs.pipeline import obstacle_aoi_for

    text = re.sub(r"\s+", " ", _subparser("experiment").format_help())
    assert "sat*aoi" not in text and "'core' (the learner's default: within aoi cells, obstacle_aoi = aoi)" in text
    # and the code: 'core' leaves obstacle_aoi unset, so the learner uses aoi cells
    assert obstacle_aoi_for([[True]], sat=0.25, eq7_margin="core") is None
    config = fml_drake.FmlConfig(sat=0.25, aoi=5)
    assert config.effective_obstacle_aoi == 5


def test_a_user_error_is_one_line_on_stderr_with_exit_code_2_and_no_drake_info():
    result = _run("-m", "fml_drake", "loop", "--scenario", "no_such_scene", "--no-html", "--no-rrd",
                  "--out", os.devnull + "_never")
    assert result.returncode == 2
    assert "unknown scenario 'no_such_scene'" in result.stderr
    assert "Traceback" not in result.stderr and "INFO" not in result.stderr and result.stdout == ""


def test_an_unknown_experiment_is_a_user_error():
    result = _run("-m", "fml_drake", "experiment", "7", "--no-html")
    assert result.returncode == 2 and "expected 1..5, 'all' or 'pour'" in result.stderr
    assert "Traceback" not in result.stderr


def test_meshcat_starts_without_printing_its_address():
    probe = ("from fml_drake.cli import quiet_drake\nquiet_drake()\nfrom pydrake.geometry import StartMeshcat\n"
             "meshcat = StartMeshcat()\nprint('port', meshcat.port())")
    result = _run("-c", probe)
    assert result.returncode == 0, result.stderr
    assert "port" in result.stdout
    assert "INFO" not in result.stderr and "listening" not in result.stderr + result.stdout


def test_a_scenario_file_that_is_not_yaml_is_a_user_error(tmp_path):
    broken = tmp_path / "broken.scenario.yaml"
    broken.write_text("directives: [\n  - unfinished", encoding="utf-8")
    result = _run("-m", "fml_drake", "loop", "--scenario", str(broken), "--no-html", "--no-rrd",
                  "--out", str(tmp_path / "never"))
    assert result.returncode == 2 and "is not valid YAML" in result.stderr and ", line " in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "never").exists()
