"""The ``furuta-ros`` command line: experiments (and, as the project grows, runs and analysis)."""

import argparse
import sys

from .core.plant import READINGS


def _experiment(args):
    from .analysis.experiments import run_paper
    if args.name != 'paper':
        raise SystemExit(f'unknown experiment {args.name!r}')
    readings = args.readings or list(READINGS)
    unknown = sorted(set(readings) - set(READINGS))
    if unknown:
        raise SystemExit(f'unknown readings {unknown}; choose from {list(READINGS)}')
    run_paper(args.out, readings=readings, figures=not args.no_figures)
    return 0


def build_parser():
    """Return the argument parser of ``furuta-ros``."""
    parser = argparse.ArgumentParser(
        prog='furuta-ros',
        description='Furuta pendulum: dual adaptive neural-network control (Zabihifar et al. '
                    '2020), simulation, experiments and analysis.')
    commands = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    experiment = commands.add_parser(
        'experiment', help='run the experiments of the paper offline and write a report',
        description='Run the experiments of the paper (Tables 2-4, section 4.5) with the '
                    'offline simulator; write report.md, results.json and PNG figures.')
    experiment.add_argument('name', choices=['paper'], help='which experiment set')
    experiment.add_argument('--out', default='out/paper', help='output directory')
    experiment.add_argument('--readings', nargs='+', metavar='READING',
                            help=f'readings of Table 1, the first one is compared with the '
                                 f'paper (default: {" ".join(READINGS)})')
    experiment.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    experiment.set_defaults(handler=_experiment)
    return parser


def main(argv=None):
    """Entry point of the ``furuta-ros`` console script."""
    args = build_parser().parse_args(argv)
    return args.handler(args)


if __name__ == '__main__':
    sys.exit(main())
