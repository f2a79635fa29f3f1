"""
Launch the simulated Furuta pendulum graph: controller, disturbance_injector, plant_simulator.

    ros2 launch furuta_ros sim.launch.py controller_type:=moreno mode:=lockstep \
        scenario:=disturbed
    ros2 launch furuta_ros sim.launch.py reading:=qube_servo2      # the QUBE-Servo 2

The nodes and their parameters come from furuta_ros.tools.compose.sim_graph, the composition
``furuta-ros run`` uses; its docstring gives the parameter precedence (launch arguments beat
params_file, which beats the scenario, which beats the package's files). The launch ends by
itself, with the plant, once the plant has run the scenario's duration; ``duration:=0`` runs
until Ctrl-C. The arguments are listed below (``ros2 launch furuta_ros sim.launch.py -s``).
"""

ARGUMENTS = (
    ('controller_type', 'dual_ann', 'dual_ann, sign, shl, moreno, sicard or lqr'),
    ('mode', 'realtime', 'realtime or lockstep'),
    ('scenario', 'nominal', 'config/scenario_<name>.yaml, or a parameter file path'),
    ('duration', '', "plant time to run, s (empty: the scenario's; 0: until Ctrl-C)"),
    ('reading', 'pendulum_length', 'pendulum_length, point_mass, uniform_rods or qube_servo2 '
                                   '(its plant, 10 V motor and gains)'),
    ('motor', '', "config/motor_<motor>.yaml for the simulator (empty: the reading's own)"),
    ('friction', 'false', 'true: add config/friction_adams.yaml'),
    ('params_file', '', 'one more parameter file for every node (above the scenario)'),
    ('record', 'false', 'true: record the graph to an MCAP bag (the recorder node)'),
    ('bag', 'furuta_bag', 'the bag directory'),
)


def _graph(arg):
    from furuta_ros.tools.compose import sim_graph
    from furuta_ros.tools.launch_graph import files, flag, seconds
    return sim_graph(
        scenario=arg['scenario'], controller=arg['controller_type'], mode=arg['mode'],
        duration_s=seconds(arg['duration'], 'duration'), reading=arg['reading'],
        motor=arg['motor'] or None, friction=flag(arg['friction'], 'friction'),
        params_files=files(arg['params_file']),
        record=arg['bag'] if flag(arg['record'], 'record') else None)


def generate_launch_description():
    """Return the launch description of the simulated graph."""
    from furuta_ros.tools.launch_graph import describe
    return describe(ARGUMENTS, _graph)
