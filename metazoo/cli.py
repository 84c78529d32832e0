"""The ``metazoo`` command line. Errors are one line on stderr and a non-zero exit, never a traceback."""

from __future__ import annotations

import argparse
import functools
import importlib
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from metazoo import __version__, plugins
from metazoo.config import SECTIONS, to_yaml
from metazoo.errors import MetazooError
from metazoo.experiment import Experiment, add_experiment_arguments, resolve
from metazoo.progress import Progress


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line, like every other metazoo error."""

    def error(self, message: str) -> NoReturn:
        raise MetazooError(f"{message}; see `{self.prog} --help`")


def positive_int(text: str) -> int:
    """An argparse type: an integer of at least 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def _resolve(args: argparse.Namespace) -> Experiment:
    return resolve(method=args.method, agent=args.agent, family=args.family, preset=args.preset,
                   seed=args.seed, config_file=args.config, overrides=args.overrides)


def default_run_dir(exp: Experiment) -> Path:
    s = exp.settings
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{s.method}-{s.agent}-{s.family}-{s.preset}-s{s.seed}-{stamp}"


#: Options of ``metazoo train`` that a resumed run takes from its own folder, so ``--resume`` refuses them.
RESUME_FORBIDS = {"method": "--method", "agent": "--agent", "family": "--family", "preset": "--preset",
                  "seed": "--seed", "config": "--config", "overrides": "--set", "run_dir": "--run-dir"}


def cmd_train(args: argparse.Namespace) -> int:
    from metazoo.train import Trainer

    progress = Progress(enabled=not args.quiet)
    if args.resume:
        extra = [flag for name, flag in RESUME_FORBIDS.items() if getattr(args, name) not in (None, [])]
        if extra:
            raise MetazooError(f"--resume continues a run with its saved config and folder; drop {', '.join(extra)}")
        trainer = Trainer.resume(args.resume, progress)
    else:
        exp = _resolve(args)
        path = Path(args.run_dir) if args.run_dir else default_run_dir(exp)
        trainer = Trainer.start(exp, path, progress)
    progress.message(f"[run] {trainer.run_dir.path}")
    trainer.run()
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from metazoo.train import reevaluate, summary_line

    results = reevaluate(args.run_dir, args.episodes, Progress(enabled=not args.quiet))
    print(summary_line(results))
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    reg = plugins.registry()
    print("methods:")
    agents = reg.names("agent")
    for name in reg.names("method"):
        cls = reg.get("method", name)
        print(f"  {name:12s} agents: {', '.join(cls.agents or agents):12s} {_doc(cls)}")
    print("agents:")
    for name in agents:
        cls = reg.get("agent", name)
        print(f"  {name:12s} actions: {', '.join(cls.action_kinds):21s} {_doc(cls)}")
    print("families:")
    families = reg.names("task_sampler")
    width = max(map(len, families), default=0)
    for name in families:
        cls = reg.get("task_sampler", name)
        print(f"  {name:{width}s} actions: {', '.join(cls.action_kinds):21s} {_doc(cls)}")
    for kind, label in (("encoder", "encoders"), ("arm", "ARMs")):
        if reg.names(kind):
            print(f"{label}:")
            for name in reg.names(kind):
                print(f"  {name:12s} {_doc(reg.get(kind, name))}")
    return 0


def _doc(obj: object) -> str:
    return ((obj.__doc__ or "").strip().splitlines() or [""])[0]


def cmd_plugins(args: argparse.Namespace) -> int:
    for name, info in sorted(plugins.plugin_infos().items()):
        status = f"FAILED: {info.error}" if info.error else ("; ".join(info.problems) or "ok")
        print(f"{name:16s} {info.version:10s} {info.module:32s} {status}")
    return 0


def cmd_config_show(args: argparse.Namespace) -> int:
    exp = _resolve(args)
    if not args.fields:
        print(to_yaml(exp.to_dict()), end="")
        return 0
    models = {"experiment": type(exp.settings), "method": exp.method_cls.config_model,
              "agent": exp.agent_cls.config_model, "family": exp.family_cls.config_model}
    values = exp.to_dict()
    for section in SECTIONS:
        print(f"{section}:  # {_doc(models[section])}")
        for key, field in models[section].model_fields.items():
            print(f"  {key}: {values[section][key]!r}  # {field.description or ''}")
    return 0


#: Core modules that add their own subcommand through ``add_parser(subparsers)``. They keep heavy
#: imports inside their handlers, so that ``metazoo --help`` stays fast.
CORE_COMMAND_MODULES = ("metazoo.apps.tune", "metazoo.apps.bench", "metazoo.apps.report")


def _add_core_commands(sub: argparse._SubParsersAction) -> None:
    for name in CORE_COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        module.add_parser(sub)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="metazoo", description="Meta-RL methods, agents and task families.")
    parser.add_argument("--version", action="version", version=f"metazoo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    train = sub.add_parser("train", help="train a method on a task family and evaluate it on unseen tasks")
    add_experiment_arguments(train)
    train.add_argument("--run-dir", help="where the run is written (default: runs/<method>-<agent>-...)")
    train.add_argument("--resume", metavar="RUN_DIR", help="continue a killed run from its latest checkpoint")
    train.add_argument("--quiet", action="store_true", help="no progress lines")
    train.set_defaults(func=cmd_train)

    ev = sub.add_parser("evaluate", help="evaluate a saved run again")
    ev.add_argument("run_dir", help="a run directory written by metazoo train")
    ev.add_argument("--episodes", type=positive_int, help="episodes per test environment (default: the run's)")
    ev.add_argument("--quiet", action="store_true", help="no progress lines")
    ev.set_defaults(func=cmd_evaluate)

    sub.add_parser("list", help="methods, agents, families, encoders and ARMs").set_defaults(func=cmd_list)
    sub.add_parser("plugins", help="loaded plugins and their versions").set_defaults(func=cmd_plugins)

    config = sub.add_parser("config", help="inspect configurations")
    config_sub = config.add_subparsers(dest="config_command", required=True)
    show = config_sub.add_parser("show", help="print the resolved config of an experiment")
    add_experiment_arguments(show)
    show.add_argument("--fields", action="store_true", help="every key with its description")
    show.set_defaults(func=cmd_config_show)

    _add_core_commands(sub)
    for entry in plugins.registry().entries["command"].values():
        entry.obj(sub)
    return parser


#: Warnings about plugins, printed as one line each (without Python's file, line and source echo).
PLUGIN_WARNINGS = (plugins.PluginImportWarning, plugins.PluginHookWarning, plugins.PluginRegistrationWarning)


def _format_warning(default: Callable[..., str], message: Warning | str, category: type[Warning], filename: str,
                    lineno: int, line: str | None = None) -> str:
    if issubclass(category, PLUGIN_WARNINGS):
        return f"warning: {message}\n"
    return default(message, category, filename, lineno, line)


def main(argv: Sequence[str] | None = None) -> int:
    warnings.filterwarnings("ignore", category=UserWarning, module="stable_baselines3")
    formatted = warnings.formatwarning
    warnings.formatwarning = functools.partial(_format_warning, formatted)
    try:
        return _main(argv)
    finally:
        warnings.formatwarning = formatted


def _main(argv: Sequence[str] | None) -> int:
    try:
        parser = build_parser()
        args, extra = parser.parse_known_args(argv)
        if extra:
            command = " ".join(filter(None, (args.command, getattr(args, "config_command", None))))
            raise MetazooError(f"unrecognized arguments: {' '.join(extra)}; see `metazoo {command} --help`")
        return int(args.func(args) or 0)
    except MetazooError as exc:
        print(f"metazoo: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("metazoo: interrupted; resume with `metazoo train --resume RUN_DIR`", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
