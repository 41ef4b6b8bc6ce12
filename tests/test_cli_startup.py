"""The command line answers at once: ``--help`` and ``--version`` import no command and neither
NumPy nor SciPy; a command loads its own module only, and its help is whole.

Each case runs in a fresh interpreter, since this test session has imported everything already.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from conftest import ROOT

from smplmocap.cli import SUBCOMMANDS, build_parser

_PROBE = (
    "import json, sys\n"
    "from smplmocap.cli import main\n"
    "code = main(sys.argv[1:])\n"
    "names = sorted(m for m in sys.modules if m.split('.')[0] in "
    "('numpy', 'scipy', 'smplmocap'))\n"
    "print(json.dumps({'code': code, 'modules': names}), file=sys.stderr)\n"
)


def _loaded(*argv: str) -> tuple[int, set[str]]:
    """Exit code and the numpy / scipy / smplmocap modules loaded by ``smplmocap ARGV``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True,
                         env=env, check=False)  # fmt: skip
    report = json.loads(res.stderr.strip().splitlines()[-1])
    return report["code"], {m.split(".")[0] if m.split(".")[0] != "smplmocap" else m
                            for m in report["modules"]}  # fmt: skip


@pytest.mark.parametrize("flag", ["--help", "--version"])
def test_help_and_version_load_no_command_and_no_numpy(flag):
    code, modules = _loaded(flag)
    assert code == 0
    assert "numpy" not in modules and "scipy" not in modules, sorted(modules)
    assert not any(m.startswith("smplmocap.commands.") and m != "smplmocap.commands._args"
                   for m in modules), sorted(modules)  # fmt: skip


def test_a_command_loads_its_own_module_only():
    code, modules = _loaded("info", "--help")
    assert code == 0
    commands = {m for m in modules if m.startswith("smplmocap.commands.")}
    assert commands == {"smplmocap.commands._args", "smplmocap.commands.info"}


def test_the_shared_options_build_without_numpy():
    """``commands._args`` stays light: the options of every command but ``--fps`` (whose help
    names the AMC reader's default rate) are defined with the standard library alone."""
    probe = (
        "import argparse, sys\n"
        "from smplmocap.commands import _args\n"
        "p = argparse.ArgumentParser()\n"
        "_args.add_model_argument(p); _args.add_out_fps_argument(p); _args.add_scale_argument(p)\n"
        "_args.add_joint_map_argument(p); _args.add_capture_up_argument(p)\n"
        "_args.add_feet_arguments(p); _args.add_hands_argument(p)\n"
        "a = p.parse_args(['--scale', '0.01', '--out-fps', '30'])\n"
        "_args.check_positive(a, 'scale', 'out_fps')\n"
        "print(sorted(m for m in ('numpy', 'scipy') if m in sys.modules))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env,
                         check=True)  # fmt: skip
    assert res.stdout.strip() == "[]"


def test_every_command_is_listed_and_its_parser_is_whole():
    parser = build_parser()
    text = " ".join(parser.format_help().split())
    choices = parser._subparsers._group_actions[0].choices
    assert list(choices) == list(SUBCOMMANDS)
    for name, (_, summary) in SUBCOMMANDS.items():
        assert f"{name} {summary}" in text
        sub_help = choices[name].format_help()  # completes the command's parser
        assert sub_help.startswith(f"usage: smplmocap {name} ") and "--help" in sub_help
        assert summary in " ".join(sub_help.split())
    args = parser.parse_args(["convert", "a.asf", "b.amc", "-o", "x.npz", "--fps", "60"])
    from smplmocap.commands import convert

    assert args._run is convert.run and args.fps == 60.0 and args.output == "x.npz"


def test_cli_re_exports_the_shared_options():
    from smplmocap import cli
    from smplmocap.commands import _args

    for name in _args.__all__:
        assert getattr(cli, name) is getattr(_args, name)
