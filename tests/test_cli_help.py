"""Every option of every command explains itself: help text, its default, its choices."""

import argparse
import re

import pytest

from mcquad.cli import build_parser
from mcquad.cli.helptext import method_names, rule_names


def _commands():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def _options(p):
    for a in p._actions:
        if isinstance(a, (argparse._HelpAction, argparse._VersionAction)):
            continue
        yield a


def test_every_option_of_every_command_has_help_with_its_default():
    missing = []
    for name, p in _commands().items():
        assert p.description or p.format_usage(), name
        for a in _options(p):
            label = f"{name} {'/'.join(a.option_strings) or a.dest}"
            text = a.help or ""
            if len(text.split()) < 2:
                missing.append(f"{label}: no help")
            elif a.option_strings and not a.required and a.nargs != 0 and "default" not in text:
                # an optional option taking a value says what happens without it
                missing.append(f"{label}: help does not say its default")
            if a.choices is not None and not all(str(c) in text for c in a.choices):
                missing.append(f"{label}: help does not list its choices")
    assert not missing, "\n".join(missing)


def test_help_lists_the_registries():
    cmds = _commands()
    for command, default in (("estimate", "adaptive"), ("evaluate", "auto")):
        helps = {a.dest: a.help % vars(a) for a in cmds[command]._actions}
        for m in method_names():
            assert m in helps["method"], (command, m)
        for r in rule_names():
            assert r in helps["rule"]
        assert f"(default: {default}" in helps["method"]


def test_a_rule_registered_later_appears_in_the_help():
    from mcquad import quadrature as q

    rule = q.rules.get_rule("trapezoid")
    q.register_rule(rule.__class__(**{**rule.__dict__, "name": "help_probe_rule"}))
    try:
        estimate = {a.dest: a.help for a in _commands()["estimate"]._actions}
        assert "help_probe_rule" in estimate["rule"]
    finally:
        q.rules.RULES.pop("help_probe_rule")


def test_help_renders_for_every_command(capsys):
    for name in _commands():
        with pytest.raises(SystemExit) as e:
            build_parser().parse_args([name, "--help"])
        assert e.value.code == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: mcquad {name}"), out[:200]


def test_train_help_states_the_trainers_defaults():
    torch = pytest.importorskip("torch", reason="the trainer's Config needs torch (the train extra)")
    assert torch
    from mcquad.dau.trainer import Config

    train = {a.dest: a for a in _commands()["train-dau"]._actions}
    for dest, value in (("utd", Config.utd), ("batch", Config.batch), ("warmup", Config.warmup),
                        ("steps", Config.steps), ("seed", Config.seed), ("n_envs", Config.n_envs)):
        a = train[dest]
        stated = a.default if a.default is not None else float(re.search(r"default: ([\d.]+)", a.help)[1])
        assert stated == value, dest
