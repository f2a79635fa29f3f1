"""The ``furuta-ros`` command line: experiments (and, as the project grows, runs and analysis)."""

import argparse
import sys

from .core.plant import READINGS
from .tools.run import RUN_READINGS


def _beyond_the_paper(args):
    """Run swingup, qube or robustness into out/<name> (or --out); return the exit code."""
    import importlib
    module = importlib.import_module(f'.analysis.{args.name}', __package__)
    out = args.out if args.out != 'out/paper' else f'out/{args.name}'
    kwargs = {'runs': args.runs, 'seed': args.seed} if args.name == 'robustness' else {}
    getattr(module, f'run_{args.name}')(out, figures=not args.no_figures, **kwargs)
    print(f'wrote {out}/report.md, results.json'
          + ('' if args.no_figures else f', {args.name}.png'))
    return 0


def _experiment(args):
    if args.name in ('swingup', 'qube', 'robustness'):
        return _beyond_the_paper(args)
    from .analysis.experiments import RecordingLost, run_paper
    readings = args.readings or list(READINGS)
    unknown = sorted(set(readings) - set(READINGS))
    if unknown:
        raise SystemExit(f'unknown readings {unknown}; choose from {list(READINGS)}')
    try:
        run_paper(args.out, readings=readings, figures=not args.no_figures,
                  graph_modes=tuple(args.graph or ()))
    except RecordingLost as error:
        print(f'error: {error}', file=sys.stderr)
        return 1
    return 0


def _run(args):
    from .core.params import ParameterError
    from .tools.run import main as run_main
    try:
        return run_main(args)
    except (ParameterError, FileNotFoundError) as error:
        print(f'furuta-ros run: error: {error}', file=sys.stderr)
        return 2


def _analyze(args):
    from .analysis.bags import analyze
    from .bag.reader import BagError
    try:
        rows = analyze(args.bag, args.out, figures=not args.no_figures,
                       skip_damaged=args.skip_damaged)
    except BagError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    print(f'analysed {len(rows)} bag(s): wrote {args.out}/report.md, results.json, CSV and '
          f'figures')
    for row in rows:
        if row['skipped'].get('chunks'):
            print(f'warning: {row["bag"]}: skipped {row["skipped"]["chunks"]} damaged '
                  f'chunk(s), {row["skipped"]["messages"]} message(s)', file=sys.stderr)
    return 0


def _bag(args):
    from .bag.reader import BagError, BagReader
    try:
        if args.action == 'repair':
            from .bag.repair import repair
            count, dropped, path = repair(args.bag)
            print(f'repaired {path}: {count} messages recovered, {dropped} damaged chunk(s) '
                  f'dropped (original kept as {path}.orig)')
            return 0
        with BagReader(args.bag) as reader:
            files = f', {len(reader.files)} files' if len(reader.files) > 1 else ''
            print(f'{reader.path}: profile {reader.header.profile!r}, '
                  f'{reader.message_count} messages{files}')
            for topic, (type_name, count) in sorted(reader.topics.items()):
                print(f'  {topic:<32} {type_name:<40} {count}')
    except BagError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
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
                    'offline simulator, the swing-up from hanging over a range of torque '
                    'limits, the batched robustness study, or every controller on the QUBE-'
                    'Servo 2; write report.md, results.json and PNG figures.')
    experiment.add_argument('name', choices=['paper', 'swingup', 'robustness', 'qube'],
                            help='which experiment set')
    experiment.add_argument('--runs', type=int, default=1000,
                            help='robustness: runs per controller (one batch each)')
    experiment.add_argument('--seed', type=int, default=0, help='robustness: seed of the draws')
    experiment.add_argument('--out', default='out/paper',
                            help='output directory (default out/<name>)')
    experiment.add_argument('--readings', nargs='+', metavar='READING',
                            help=f'readings of Table 1, the first one is compared with the '
                                 f'paper (default: {" ".join(READINGS)})')
    experiment.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    experiment.add_argument('--graph', nargs='+', choices=['lockstep', 'realtime'],
                            help='also run Tables 2 and 3 through the ROS 2 node graph in '
                                 'these modes and compare them with the offline runs')
    experiment.set_defaults(handler=_experiment)

    run = commands.add_parser(
        'run', help='run a scenario through the ROS 2 node graph (one process per node)',
        description='Start controller, disturbance_injector and plant_simulator as separate '
                    'processes on a private ROS domain, supervise them, stop them at the end '
                    '(or on Ctrl-C) and report the outcome.')
    run.add_argument('scenario', help='nominal, disturbed (config/scenario_*.yaml) or a path')
    run.add_argument('--controller', default='dual_ann',
                     help='dual_ann, sign, shl, moreno, sicard or lqr')
    run.add_argument('--mode', choices=['realtime', 'lockstep'], default='realtime')
    run.add_argument('--duration', type=float, help='seconds of plant time (default: the '
                                                    "scenario's)")
    run.add_argument('--reading', choices=list(RUN_READINGS), default=READINGS[0],
                     help='a reading of Table 1, or qube_servo2 (its plant, 10 V motor and '
                          'controller_qube_servo2.yaml gains)')
    run.add_argument('--friction', action='store_true', help='add the ADAMS friction model')
    run.add_argument('--motor', help='config/motor_<MOTOR>.yaml for the simulator (default: '
                                     "the reading's own; none: an ideal torque source)")
    run.add_argument('--params-file', action='append', default=[], metavar='FILE',
                     help='one more parameter file for every node, above the scenario '
                          '(repeatable; docs: parameter precedence)')
    run.add_argument('--out', help='write run.json, states.npz and the node logs here')
    run.add_argument('--record', metavar='BAG', help='record every topic into this bag '
                                                     '(rosbag2 MCAP layout)')
    run.set_defaults(handler=_run)

    analyze = commands.add_parser(
        'analyze', help='turn bags into the metrics of the paper, CSV and figures',
        description='Analyse a bag (or every bag under a directory): metrics of section 4.3 '
                    'from /joint_states, the offline simulation of the same run beside them '
                    'when the bag names it, the numbers of the paper; report.md, results.json, '
                    'CSV and PNG.')
    analyze.add_argument('bag', help='a bag directory, .mcap file, or a directory of bags')
    analyze.add_argument('--out', default='out/analysis', help='output directory')
    analyze.add_argument('--no-figures', action='store_true')
    analyze.add_argument('--skip-damaged', action='store_true',
                         help='leave out chunks whose CRC fails, and report how many, instead '
                              'of refusing the bag')
    analyze.set_defaults(handler=_analyze)

    bag = commands.add_parser('bag', help='inspect or repair an MCAP bag',
                              description='info: topics, types and counts of a bag. repair: '
                                          'rewrite a bag whose recorder was killed, keeping '
                                          'every complete chunk.')
    bag.add_argument('action', choices=['info', 'repair'])
    bag.add_argument('bag', help='a bag directory or .mcap file')
    bag.set_defaults(handler=_bag)
    return parser


def main(argv=None):
    """Entry point of the ``furuta-ros`` console script."""
    args = build_parser().parse_args(argv)
    return args.handler(args)


if __name__ == '__main__':
    sys.exit(main())
