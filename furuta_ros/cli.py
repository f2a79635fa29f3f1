"""The ``furuta-ros`` command line: experiments, runs through the graph, bag analysis."""

import argparse
import sys

from .core.plant import READINGS
from .tools.run import RUN_READINGS


def _paper(args):
    from .analysis.paper import RecordingLost, run_paper
    unknown = sorted(set(args.readings) - set(READINGS))
    if unknown:
        raise SystemExit(f'unknown readings {unknown}; choose from {list(READINGS)}')
    try:
        run_paper(args.out, readings=args.readings, figures=not args.no_figures,
                  graph_modes=tuple(args.graph or ()))
    except RecordingLost as error:
        print(f'error: {error}', file=sys.stderr)
        return 1
    return 0


def _wrote(args, name):
    print(f'wrote {args.out}/report.md, results.json'
          + ('' if args.no_figures else f', {name}.png'))
    return 0


def _swingup(args):
    from .analysis.swingup import run_swingup
    run_swingup(args.out, figures=not args.no_figures)
    return _wrote(args, 'swingup')


def _robustness(args):
    from .analysis.robustness import run_robustness
    try:
        run_robustness(args.out, runs=args.runs, seed=args.seed, figures=not args.no_figures,
                       plant_files=tuple(args.plant or ()), region=args.region)
    except (ValueError, FileNotFoundError, OSError) as error:
        print(f'furuta-ros experiment robustness: error: {error}', file=sys.stderr)
        return 2
    return _wrote(args, 'robustness')


def _qube(args):
    from .analysis.qube import run_qube
    run_qube(args.out, figures=not args.no_figures)
    return _wrote(args, 'qube')


def _paper_options(parser):
    parser.add_argument('--readings', nargs='+', metavar='READING', default=list(READINGS),
                        help=f'readings of Table 1, the first one is compared with the paper '
                             f'(default: {" ".join(READINGS)})')
    parser.add_argument('--graph', nargs='+', choices=['lockstep', 'realtime'],
                        help='also run Tables 2 and 3 through the ROS 2 node graph in these '
                             'modes and compare them with the offline runs')


def _robustness_options(parser):
    parser.add_argument('--runs', type=int, default=1000, help='runs per controller (one '
                                                               'batch each)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the draws')
    parser.add_argument('--plant', nargs='+', metavar='FILE',
                        help="the nominal plant (parameter files; furuta-ros identify's "
                             'plant_identified.yaml), default plant_pendulum_length.yaml')
    parser.add_argument('--region', metavar='JSON',
                        help="draw the plants from furuta-ros identify's identification.json "
                             '(its confidence region) instead of +-20 %% about the nominal')


# name -> (help, its own options, handler). Each writes report.md, results.json and figures.
EXPERIMENTS = {
    'paper': ("the paper's Tables 2-4 and section 4.5 offline, every reading of Table 1",
              _paper_options, _paper),
    'swingup': ('the swing-up from hanging over a range of torque limits', None, _swingup),
    'robustness': ('every controller over batches of perturbed plants and conditions',
                   _robustness_options, _robustness),
    'qube': ('every controller on the Quanser QUBE-Servo 2', None, _qube),
}


def _run(args):
    from .core.params import ParameterError
    from .tools.run import main as run_main
    try:
        return run_main(args)
    except (ParameterError, FileNotFoundError) as error:
        print(f'furuta-ros run: error: {error}', file=sys.stderr)
        return 2


def _analyze(args):
    from .analysis.analyze import analyze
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


def _identify(args):
    from .analysis.identification import main as identify_main
    return identify_main(args)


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
        'experiment', help='run an experiment offline and write a report',
        description='Run one experiment with the offline simulator; write report.md, '
                    'results.json and PNG figures into --out (default out/<name>).')
    names = experiment.add_subparsers(dest='name', metavar='NAME', required=True)
    for name, (text, add_options, handler) in EXPERIMENTS.items():
        sub = names.add_parser(name, help=text, description=text)
        sub.add_argument('--out', default=f'out/{name}', help='output directory')
        sub.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
        if add_options:
            add_options(sub)
        sub.set_defaults(handler=handler)

    run = commands.add_parser(
        'run', help='run a scenario through the ROS 2 node graph (one process per node)',
        description='Start controller, disturbance_injector and plant_simulator as separate '
                    'processes on a private ROS domain, supervise them, stop them at the end '
                    '(or on Ctrl-C) and report the outcome. Several scenarios run one after '
                    'another through the same processes (component containers), each from '
                    'a fresh start.')
    run.add_argument('scenario', nargs='+',
                     help='nominal, disturbed (config/scenario_*.yaml) or a path; several: '
                          'one run each, --out and --record then name directories holding '
                          'one per run (<k>_<scenario>)')
    run.add_argument('--controller', default='dual_ann',
                     help='dual_ann, sign, shl, moreno, sicard or lqr')
    run.add_argument('--mode', choices=['realtime', 'lockstep'], default='realtime')
    run.add_argument('--duration', type=float, help='seconds of plant time (default: the '
                                                    "scenario's)")
    run.add_argument('--reading', choices=list(RUN_READINGS), default=READINGS[0],
                     help='a reading of Table 1, or qube_servo2 (its plant, 10 V motor and '
                          'controller_qube_servo2.yaml gains)')
    run.add_argument('--friction', action='store_true', help='add the ADAMS friction model')
    run.add_argument('--plant', metavar='FILE',
                     help="a plant parameter file in place of the reading's, for every node "
                          "(furuta-ros identify's plant_identified.yaml)")
    run.add_argument('--motor', help='config/motor_<MOTOR>.yaml for the simulator (default: '
                                     "the reading's own; none: an ideal torque source)")
    run.add_argument('--params-file', action='append', default=[], metavar='FILE',
                     help='one more parameter file for every node, above the scenario '
                          '(repeatable; docs: parameter precedence)')
    run.add_argument('--out', help='write run.json, states.npz and the node logs here')
    run.add_argument('--record', metavar='BAG', help='record every topic into this bag '
                                                     '(rosbag2 MCAP layout)')
    run.add_argument('--compose', action='store_true',
                     help='load plant, controller and injector into one component container '
                          '(one process, one thread: lockstep runs several times faster); '
                          'the recorder keeps its own')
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

    identify = commands.add_parser(
        'identify', help='identify the plant from excitation bags',
        description='Fit the base parameters of eq. (1) and the friction of each joint to '
                    'bags recorded under excitation (docs/identification.md); replay held-out '
                    'data through the identified and the nominal plant. Writes '
                    'plant_identified.yaml, identification.json and report.md into --out.')
    identify.add_argument('bag', nargs='+', help='bag directories, .mcap files or directories '
                                                 'of bags')
    identify.add_argument('--out', default='out/identification', help='output directory')
    identify.add_argument('--nominal', nargs='+', metavar='FILE',
                          help='the nominal plant to compare with (parameter files; default: '
                               'the one the bags name, else plant_pendulum_length.yaml)')
    identify.add_argument('--motor', nargs='+', metavar='FILE',
                          help="the nominal motor a hardware bag's volts drive (parameter "
                               'files; default: motor_armandpl.yaml); its L / R is held')
    identify.add_argument('--stiction-velocity', nargs=2, type=float, metavar=('ARM', 'PEND'),
                          help="the model's stiction speeds, rad/s (default: the nominal "
                               "plant's, raised until an RK4 step of the record is stable)")
    identify.add_argument('--bootstrap', type=int, default=200,
                          help='resamples of the block bootstrap (0: none)')
    identify.add_argument('--seed', type=int, default=0, help='seed of the bootstrap')
    identify.add_argument('--no-figures', action='store_true')
    identify.set_defaults(handler=_identify)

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
