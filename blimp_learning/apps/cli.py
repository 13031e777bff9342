"""The `blimp` command: demo, replay, eval, experiment.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``run(args) -> int``; it is imported only when asked for, so a subcommand whose module
is not built yet reports that clearly instead of failing with a traceback.
"""
import argparse
import importlib
import sys

COMMANDS = {
    'demo': ('blimp_learning.apps.demo',
             'run the simulated closed loop (sim, learner, controller, recorder)'),
    'replay': ('blimp_learning.ros.replay', 'publish a recorded bag in lockstep with /clock'),
    'eval': ('blimp_learning.bag.evaluate', 'learning curve and tracking report of a bag, offline'),
    'experiment': ('blimp_learning.apps.experiments.cli', "reproduce the paper's offline experiments"),
}


def _load(name: str):
    module_name = COMMANDS[name][0]
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            return None
        raise


def main(argv=None) -> int:
    """Dispatch `blimp COMMAND [args]`; return the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    from blimp_learning.share import config_dir, docs_dir, samples_dir
    parser = argparse.ArgumentParser(
        prog='blimp', description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,   # the paths unwrapped
        epilog=f'node config: {config_dir()}\nsample bags: {samples_dir()}\ndocs:        {docs_dir()}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    if not argv:
        parser.print_help(sys.stderr)
        return 2
    if argv[0] not in COMMANDS:
        parser.parse_args(argv)  # prints the usage error and exits 2 (or 0 for --help)
        return 2
    name, rest = argv[0], argv[1:]
    module = _load(name)
    if module is None:
        print(f'blimp {name}: not built yet in this version', file=sys.stderr)
        return 2
    cmd_parser = argparse.ArgumentParser(prog=f'blimp {name}', description=COMMANDS[name][1])
    module.add_arguments(cmd_parser)
    args = cmd_parser.parse_args(rest)
    try:
        return int(module.run(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
