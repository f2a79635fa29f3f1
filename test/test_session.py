"""Runs through a graph started once (tools/session.py) against runs through fresh processes."""

import concurrent.futures
import os
import signal
import subprocess
import sys
import threading
import time

from furuta_ros.analysis.bags import load_bag
from furuta_ros.core.contract import COMMAND_TOPIC, JOINT_NAMES, STATE_TOPIC
from furuta_ros.tools.graph import executable, graph_environment, Process
from furuta_ros.tools.run import COMPOSED, run_scenario
from furuta_ros.tools.session import _last_words, GraphSession, SessionError
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .graph_helpers import next_domain, Peer
from .ros2_tools import unclean_lines

pytestmark = pytest.mark.graph

# (scenario, controller, plant seconds, injector start): the pulse of the middle run must
# not reach the run after it.
RUNS = (('nominal', 'dual_ann', 1.5, None), ('disturbed', 'sicard', 1.5, 0.4),
        ('nominal', 'dual_ann', 1.5, None))


def _run(job, tmp_path, index, session=None, together=()):
    scenario, controller, duration, start = job
    extra = {'disturbance_injector': {'start_s': start}} if start is not None else None
    bag = str(tmp_path / f'bag_{index}_{"session" if session else "fresh"}')
    run = run_scenario(scenario, controller, 'lockstep', duration_s=duration, extra=extra,
                       record=bag, session=session, together=together,
                       domain_id=None if session else next_domain())
    return run, load_bag(bag)


def _streams(counts):
    return {topic: count for topic, count in counts.items() if topic != '/diagnostics'}


def test_a_reused_graph_gives_what_fresh_processes_give(tmp_path):
    """
    Lockstep runs in one session equal runs of their own processes to 1e-9.

    Three with a container per node, then the middle one again with plant, controller and
    injector in one container (--compose).
    """
    with GraphSession(domain_id=next_domain(), log_dir=str(tmp_path / 'containers')) as session:
        reused = [_run(job, tmp_path, k, session) for k, job in enumerate(RUNS)]
        assert session.runs == 3 and len(session.containers) == 4
        pids = {role: c.process.popen.pid for role, c in session.containers.items()}
        reused.append(_run(RUNS[1], tmp_path, 3, session, COMPOSED))
        assert len(session.containers) == 5
    fresh = [_run(job, tmp_path, k) for k, job in enumerate(RUNS[:2])]
    for (run, bag), (reference, reference_bag) in zip(reused, fresh + fresh):
        assert run.states == reference.states == 1501 and run.missing_periods == 0
        assert np.max(np.abs(run.graph.state - reference.graph.state)) < 1e-9
        assert np.max(np.abs(run.graph.commands - reference.graph.commands)) < 1e-9
        assert all(code == 0 for code in run.exit_codes.values()), run.exit_codes
        # The bags too: every message of the run, none of the one before it (the 1 Hz
        # diagnostics go by wall time).
        assert _streams(bag.counts) == _streams(reference_bag.counts)
        assert np.max(np.abs(bag.state - reference_bag.state)) < 1e-9
    # The middle run's pulse is in its own states and in nobody else's.
    pulse = reused[1][0].graph.effort[:, 1]
    assert np.count_nonzero(pulse) == 100 and not np.any(reused[2][0].graph.effort[:, 1])
    assert len(set(pids.values())) == 4  # one process per node, kept for all three runs


def test_a_refused_load_is_reported_and_the_session_goes_on(tmp_path):
    with GraphSession(domain_id=next_domain(), log_dir=str(tmp_path / 'containers')) as session:
        bad = run_scenario('nominal', 'dual_ann', 'lockstep', duration_s=0.5, session=session,
                           extra={'plant_simulator': {'rate_hz': -5.0}})
        assert bad.exit_codes['plant_simulator'] == 2
        assert 'rate_hz' in bad.graph.logs['plant_simulator'].splitlines()[-1]
        assert bad.states == 0
        good = run_scenario('nominal', 'dual_ann', 'lockstep', duration_s=0.5,
                            session=session)
        assert good.states == 501 and not good.fell
        assert all(code == 0 for code in good.exit_codes.values()), good.exit_codes


def test_a_dead_container_ends_the_session_with_its_reason(tmp_path):
    with GraphSession(domain_id=next_domain(), log_dir=str(tmp_path / 'containers')) as session:
        run_scenario('nominal', 'lqr', 'lockstep', duration_s=0.2, session=session)
        session.containers['controller'].process.popen.kill()
        session.containers['controller'].process.popen.wait()
        with pytest.raises(SessionError, match='controller_container exited with -9'):
            run_scenario('nominal', 'lqr', 'lockstep', duration_s=0.2, session=session)


def test_a_query_left_unanswered_is_sent_again_and_its_answer_taken(tmp_path):
    """
    The container stopped (SIGSTOP) for 2.5 s: list_nodes is resent each second, then answered.

    The path a query takes when a container drops its answer (GraphSession._confirm_matched):
    the unanswered requests are forgotten, the answers to them that come late are ignored.
    """
    with GraphSession(domain_id=next_domain(), log_dir=str(tmp_path / 'containers')) as session:
        run_scenario('nominal', 'lqr', 'lockstep', duration_s=0.2, session=session)
        container = session.containers['controller']
        sent = []
        send = container.list.call_async
        container.list.call_async = lambda request: sent.append(request) or send(request)
        pid = container.process.popen.pid
        os.kill(pid, signal.SIGSTOP)
        resume = threading.Timer(2.5, os.kill, (pid, signal.SIGCONT))
        resume.start()
        try:
            assert session._listed(container) == set()  # the run's nodes are unloaded
        finally:
            resume.cancel()
            os.kill(pid, signal.SIGCONT)
        assert len(sent) >= 3, len(sent)
        session.collector.spin_for(0.2)  # the answered request's done callback runs
        assert not container.list._pending_requests  # the unanswered ones are forgotten
        run = run_scenario('nominal', 'lqr', 'lockstep', duration_s=0.2, session=session)
        assert all(code == 0 for code in run.exit_codes.values()), run.exit_codes


def test_furuta_ros_run_takes_several_scenarios(tmp_path):
    """The user's command: two scenarios, one graph, a bag and an outcome for each."""
    out, bags = tmp_path / 'out', tmp_path / 'bags'
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()))
    done = subprocess.run(
        [os.path.join(os.path.dirname(sys.executable), 'furuta-ros'), 'run', 'nominal',
         'disturbed', '--mode', 'lockstep', '--controller', 'lqr', '--duration', '0.5',
         '--out', str(out), '--record', str(bags)],
        capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = [line for line in done.stdout.splitlines() if ' / lqr / lockstep: ' in line]
    assert [line.split(' / ')[0] for line in lines] == ['nominal', 'disturbed']
    assert all('balanced; 501 states, 501 commands, 0 missing' in line for line in lines)
    for name in ('1_nominal', '2_disturbed'):
        assert load_bag(str(bags / name)).counts['/joint_states'] == 501
        assert (out / name / 'run.json').is_file()
        assert (out / name / 'plant_simulator.log').is_file()


def test_an_unknown_scenario_among_several_is_refused_before_any_run(tmp_path):
    done = subprocess.run(
        [os.path.join(os.path.dirname(sys.executable), 'furuta-ros'), 'run', 'nominal',
         'nosuch', '--mode', 'lockstep'], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "unknown scenario 'nosuch'" in done.stderr.strip().splitlines()[-1]


def test_the_papers_graph_runs_go_through_one_session(tmp_path):
    """Run ``experiment paper --graph lockstep`` for one controller: whole bags, as offline."""
    import io
    from furuta_ros.analysis.runs import graph_runs
    stream = io.StringIO()
    rows = graph_runs('pendulum_length', ('lockstep',), str(tmp_path), stream,
                      controllers=('lqr',))
    assert [row['scenario'] for row in rows] == ['nominal', 'disturbed'], stream.getvalue()
    for row in rows:
        assert row['states'] == row['commands'] == 10001 and row['missing_periods'] == 0
        assert row['lost'] == {} and row['published'], row
        assert row['max_deviation_from_offline_rad'] < 1e-9
        assert not row['fell'] and set(row['exit_codes'].values()) == {0}
    # One graph for both: the lockstep chain's container and the recorder's.
    assert sorted(os.listdir(tmp_path / 'graph_logs' / 'containers')) == [
        'recorder_container.log', 'together_container.log']


def test_without_composition_interfaces_several_scenarios_run_as_processes(tmp_path):
    """Without composition_interfaces (not on PyPI) runs go through processes of their own."""
    blocked = ('import sys; sys.modules["composition_interfaces"] = None; '
               'sys.modules["composition_interfaces.srv"] = None; '
               'from furuta_ros.cli import main; sys.exit(main(sys.argv[1:]))')
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()))
    args = ['run', 'nominal', 'disturbed', '--mode', 'lockstep', '--controller', 'lqr',
            '--duration', '0.3', '--record', str(tmp_path / 'bags')]
    done = subprocess.run([sys.executable, '-c', blocked] + args, capture_output=True,
                          text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'one set of processes per run: composition_interfaces is not installed' in (
        done.stderr)
    assert done.stdout.count('balanced; 301 states, 301 commands, 0 missing') == 2
    composed = subprocess.run([sys.executable, '-c', blocked] + args[:-2] + ['--compose'],
                              capture_output=True, text=True, timeout=60, env=env)
    assert composed.returncode == 2
    assert '--compose needs component containers' in composed.stderr.strip().splitlines()[-1]


def _flood_states(domain_id, stop):
    """Publish states as fast as this thread can until ``stop`` is set; return how many."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('state_flood', context=context)
    publisher = node.create_publisher(JointState, STATE_TOPIC, 10)
    sent = 0
    try:
        while not stop.is_set():
            msg = JointState(name=list(JOINT_NAMES), position=[0.0, 0.01],
                             velocity=[0.0, 0.0], effort=[0.0, 0.0])
            msg.header.stamp = node.get_clock().now().to_msg()
            publisher.publish(msg)
            sent += 1
            time.sleep(0.0002)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return sent


def test_a_node_unloaded_amid_its_messages_leaves_the_container_serving(tmp_path):
    """
    The controller, loaded and unloaded 20 times while states stream in, never kills its host.

    Each state the controller takes it answers with a command: a state taken after the node's
    publisher was destroyed would raise in the container's executor and end the process.
    """
    from composition_interfaces.srv import ListNodes, LoadNode, UnloadNode
    domain_id = next_domain()
    env = graph_environment(domain_id)
    container = Process(None, env, str(tmp_path), log_name='container',
                        command=executable('container') + ['--ros-args', '-r',
                                                           '__node:=furuta_container'])
    peer, stop = Peer(domain_id), threading.Event()
    pool = concurrent.futures.ThreadPoolExecutor(1)
    flood = pool.submit(_flood_states, domain_id, stop)
    prefix = '/furuta_container/_container/'

    def listed():
        assert container.poll() is None, container.log()
        return peer.call(ListNodes, prefix + 'list_nodes', ListNodes.Request(), timeout_s=30.0,
                         resend_after_s=2.0).unique_ids

    try:
        commands = peer.collect(Float64MultiArray, COMMAND_TOPIC)
        for cycle in range(20):
            request = LoadNode.Request(package_name='furuta_ros',
                                       plugin_name='furuta_ros::ControllerNode')
            request.parameters = [Parameter('controller_type', value='lqr').to_parameter_msg()]
            loaded = peer.call(LoadNode, prefix + 'load_node', request, timeout_s=30.0)
            assert loaded is not None and loaded.success, (cycle, container.log())
            answered = len(commands)
            assert peer.wait_until(lambda: len(commands) > answered + 20, 30.0), (
                cycle, container.log())
            unload = UnloadNode.Request(unique_id=loaded.unique_id)
            assert peer.call(UnloadNode, prefix + 'unload_node', unload, timeout_s=30.0)
            assert peer.wait_until(lambda: not listed(), 30.0), (cycle, container.log())
    finally:
        stop.set()
        sent = flood.result(timeout=30.0)
        pool.shutdown()
        peer.close()
        container.stop()
    log = container.log()
    assert sent > 1000 and unclean_lines(log) == [], log
    assert log.count('unloaded /controller') == 20, log


def test_a_dead_containers_traceback_is_reported_with_its_place_in_the_package():
    log = ('[INFO] loaded\nTraceback (most recent call last):\n'
           '  File "/x/furuta_ros/nodes/container.py", line 154, in serve\n'
           '  File "/x/furuta_ros/nodes/controller.py", line 224, in _on_state\n'
           '  File "/x/rclpy/publisher.py", line 68, in publish\n'
           'rclpy._rclpy_pybind11.InvalidHandle: cannot use Destroyable\n')
    assert _last_words(log) == ('rclpy._rclpy_pybind11.InvalidHandle: cannot use Destroyable '
                                '(in File "/x/furuta_ros/nodes/controller.py", line 224, '
                                'in _on_state)')
    assert _last_words('[ERROR] no such plugin\n') == '[ERROR] no such plugin'
    assert _last_words('') == '(no output)'
