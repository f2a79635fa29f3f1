"""
fake_device + hardware_driver + controller over real DDS and a real pseudo-terminal.

The controller is the simulator's, unchanged; the driver's port is the fake device's symlink, as
``/dev/ttyACM0`` would be. Observers read BEST_EFFORT: a RELIABLE reader in this Python test
process that falls behind can hold a publisher for hundreds of milliseconds.
"""

import bisect
import math
import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from furuta_ros.bag.reader import BagReader
from furuta_ros.core.plant import DEFAULT_PLANT_FILE
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .graph_helpers import Graph, lease, next_domain, PauseProbe, Peer, RESEND_S

pytestmark = pytest.mark.realtime

OBSERVE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                     reliability=ReliabilityPolicy.BEST_EFFORT)


PAPER_FAKE_FILES = ('fake_device.yaml', DEFAULT_PLANT_FILE, 'fake_device_paper.yaml')


def seconds(msg):
    """Return a message's stamp in seconds."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class Rig:
    """One test's graph: the fake device, the controller, the driver, and a peer watching."""

    def __init__(self, tmp_path, record=None, autostart=True, controller_type=None,
                 watch_states=True, fake_params=None, **driver_params):
        self.port = str(tmp_path / 'ttyFURUTA')
        self._lease = lease(next_domain())
        self.graph = Graph(self._lease.__enter__().domain_id, str(tmp_path))
        self.peer = Peer(self.graph.domain_id)
        # Taking every state at 1 kHz costs this process 40 % of a core: a test about timing
        # watches only the fake's ground truth (100 Hz).
        self.states = self.peer.collect(JointState, '/joint_states', OBSERVE) if (
            watch_states) else []
        self.truth = self.peer.collect(JointState, '/fake_device/true_state', OBSERVE)
        self.diagnostics = self.peer.collect(DiagnosticArray, '/diagnostics')
        if record:
            self.graph.start('recorder', output=str(record))
        # The emulator and the driver's exchange loop share one core. This VM's hypervisor
        # stops its vCPUs together, but also one at a time for up to 100 ms; the emulator leaves
        # out only its own stops, so on another core it ran on with the last duty while the
        # loop that drives it stood still (a stop no bare-metal host makes; docs/hardware.md).
        core = os.cpu_count() - 1
        # The paper's pendulum at the paper's start (30 deg), held until the motor pushes.
        self.fake = self.graph.start('fake_device', PAPER_FAKE_FILES, port=self.port,
                                     **{'cpu_affinity': core, **(fake_params or {})})
        self.controller = self.graph.start(
            'controller', ('controller.yaml',),
            **({'controller_type': controller_type} if controller_type else {}))
        # The driver's observer models what the fake emulates: the paper's plant, no winding.
        self.driver = self.graph.start('hardware_driver',
                                       ('hardware_driver.yaml', DEFAULT_PLANT_FILE),
                                       port=self.port, autostart=autostart,
                                       stats_period_s=0.2,
                                       **{'cpu_affinity': core, 'motor.inductance_h': 0.0,
                                          'catch_window_deg': 35.0, **driver_params})

    def driver_status(self):
        """Return (level, message, values) of the newest driver diagnostics, or None."""
        for array in reversed(self.diagnostics):
            for status in array.status:
                if status.name.startswith('hardware_driver'):
                    return (status.level[0] if isinstance(status.level, bytes) else status.level,
                            status.message, {kv.key: kv.value for kv in status.values})
        return None

    def wait_for_status(self, predicate, timeout_s=10.0):
        """Spin until the newest driver status satisfies ``predicate``; return it."""
        def holds():
            status = self.driver_status()
            return status is not None and predicate(status)
        self.peer.wait_until(holds, timeout_s)
        return self.driver_status()

    def set_fault(self, kind):
        """Set the fake device's ``fault`` parameter (as ``ros2 param set`` does)."""
        request = SetParameters.Request(
            parameters=[Parameter('fault', value=kind).to_parameter_msg()])
        response = self.peer.call(SetParameters, '/fake_device/set_parameters', request,
                                  resend_after_s=RESEND_S)
        assert response is not None and response.results[0].successful

    def trigger(self, service):
        """Call one of the driver's Trigger services; return the response."""
        return self.peer.call(Trigger, f'/hardware_driver/{service}', Trigger.Request())

    def set_up_again(self, timeout_s=10.0):
        """
        Put the pendulum back at 30 deg; return once the driver reads it there.

        As a person does before a reset: the reset is the word that the robot is set up.
        """
        latest = []
        watch = self.peer.node.create_subscription(JointState, '/joint_states', latest.append,
                                                   QoSProfile(depth=1))
        assert self.peer.call(Trigger, '/fake_device/hold', Trigger.Request(),
                              resend_after_s=RESEND_S).success
        try:
            assert self.peer.wait_until(lambda: latest and abs(
                math.degrees(latest[-1].position[1]) - 30.0) < 0.5, timeout_s), self.driver.log()
        finally:
            self.peer.node.destroy_subscription(watch)

    def recover(self):
        """Set the fallen robot up again: pendulum back to 30 deg, controller and driver reset."""
        self.set_up_again()
        assert self.peer.call(Trigger, '/controller/reset', Trigger.Request(),
                              resend_after_s=RESEND_S).success
        response = self.trigger('reset')
        assert response.success, response.message
        return response

    def activate_when_watched(self):
        """Configure and activate the driver once the watchers see it and the fake device."""
        assert self.peer.wait_until(lambda: self.peer.node.count_publishers('/joint_states') > 0
                                    and len(self.truth) > 10, 30.0)
        self.peer.spin_for(1.0)
        assert change_state(self, Transition.TRANSITION_CONFIGURE)
        assert change_state(self, Transition.TRANSITION_ACTIVATE)

    def wait_for_push(self, timeout_s=10.0):
        """Wait for more than 1 N m at the motor: the catch from 30 deg pushes at the limit."""
        assert self.peer.wait_until(
            lambda: self.truth and abs(self.truth[-1].effort[0]) > 1.0, timeout_s), (
            self.driver.log())

    def close(self):
        """Stop this test's processes and the peer (once)."""
        if self.peer is None:
            return
        self.graph.stop()
        self.peer.close()
        self.peer = None
        self._lease.__exit__(None, None, None)


def change_state(rig, transition):
    """Ask the driver for a lifecycle transition (as ``ros2 lifecycle set`` does)."""
    request = ChangeState.Request()
    request.transition.id = transition
    response = rig.peer.call(ChangeState, '/hardware_driver/change_state', request)
    return response is not None and response.success


def process_alive(pid):
    """Return True while ``pid`` runs (a zombie waiting to be reaped does not)."""
    try:
        with open(f'/proc/{pid}/stat') as stat:
            return stat.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


def exchange_pid(rig):
    """Return the pid of the driver's exchange process (from /diagnostics)."""
    _, _, values = rig.wait_for_status(lambda s: 'pid' in s[2])
    return int(values['pid'])


def torque_after(rig, killed):
    """Return [(stamp, torque)] of the fake's ground truth from just before ``killed`` on."""
    return [(seconds(m), m.effort[0]) for m in rig.truth if seconds(m) > killed - 0.2]


def kill_and_expect_zero_torque(rig, process, within_s, signum=signal.SIGKILL):
    """
    Send ``signum`` to ``process``; assert the fake's motor stops pushing within ``within_s``.

    Counted on the time the machine ran (PauseProbe): a stop of the whole virtual machine holds
    the driver's watchdog and the device alike, and no deadline in wall time survives it.
    """
    probe = PauseProbe()
    process.popen.send_signal(signum)
    killed = time.time()
    rig.peer.spin_for(1.0)
    probe.stop()
    truth = torque_after(rig, killed)
    torqued = [t for t, effort in truth if effort != 0.0 and t > killed]
    last_push = max(torqued) if torqued else killed
    stopped = probe.stopped_s(killed, last_push)
    assert last_push - killed - stopped < within_s, (last_push - killed, probe.gaps, truth[:40])
    deadline = killed + within_s + probe.stopped_s(killed, killed + 1.0)
    assert truth and all(effort == 0.0 for t, effort in truth if t > deadline)


def measured_against_truth(states, truth, within_s=0.0005):
    """
    Return, per truth sample with a state stamped within ``within_s``, the error past allowance.

    The allowance is 2 deg plus the pendulum's motion over 15 ms, the filter's and the link's lag
    at most (the truth is stamped when the fake answers, the state when the driver reads it).
    A sample the watchers took without a state near it (dropped by a busy test process) counts
    for nothing rather than being compared with a state from another moment.
    """
    stamps = [seconds(s) for s in states]
    errors = []
    for sample in truth:
        stamp = seconds(sample)
        index = bisect.bisect_left(stamps, stamp)
        near = [i for i in (index - 1, index) if 0 <= i < len(stamps)
                and abs(stamps[i] - stamp) <= within_s]
        if not near:
            continue
        measured = states[min(near, key=lambda i: abs(stamps[i] - stamp))]
        error = abs(math.remainder(measured.position[1] - sample.position[1], 2 * math.pi))
        errors.append(error - math.radians(2.0) - 0.015 * abs(sample.velocity[1]))
    return errors


@pytest.fixture
def rig_factory(tmp_path):
    rigs = []

    def make(**kwargs):
        rigs.append(Rig(tmp_path, **kwargs))
        return rigs[-1]
    yield make
    for rig in rigs:
        rig.close()


def test_the_driver_serves_the_contract_and_is_recorded_like_the_simulator(rig_factory, tmp_path):
    """
    The controller runs unchanged against the driver; states are the device's; bags analyse.

    Whether it balances is the next test's question, asked without this test's 1 kHz watchers.
    """
    bag = tmp_path / 'hardware_bag'
    rig = rig_factory(record=bag, autostart=False)
    rig.activate_when_watched()  # so the watchers get its first states too
    assert rig.peer.wait_until(lambda: len(rig.states) > 2000, 30.0), rig.driver.log()
    rig.peer.spin_for(1.0)
    states = list(rig.states)
    assert [s.name for s in states[:1]] == [['arm_joint', 'pendulum_joint']]
    stamps = [seconds(s) for s in states]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert all(-math.pi <= s.position[1] < math.pi for s in states)  # wrapped, upright = 0
    assert any(s.effort[0] != 0.0 for s in states)  # the controller's torque reaches the motor
    assert all(abs(s.effort[0]) <= 4.0 + 1e-9 for s in states)  # saturated at max_torque_nm
    # The driver's states are the device's: quantised and filtered, but the true pendulum.
    errors = measured_against_truth(states, rig.truth)
    assert len(errors) > 50, (len(rig.truth), len(states))
    errors.sort()
    assert errors[len(errors) // 2] < 0.0, errors[::10]  # the median pair, with its allowance
    assert errors[int(0.9 * len(errors))] < 0.0, errors[::10]
    _, _, values = rig.wait_for_status(lambda s: 'rtt_p50_s' in s[2])
    assert float(values['rtt_p50_s']) < 0.005 and float(values['period_mean_s']) < 0.005
    rig.close()
    from furuta_ros.analysis.analyze import analyze
    (row,) = analyze(str(bag), str(tmp_path / 'analysis'), figures=False)
    assert row['messages']['/joint_states'] > 2000 and 'fell' in row
    with BagReader(str(bag)) as reader:
        assert '/effort_controller/commands' in reader.topics
    _check_motor_record(str(bag))


def _check_motor_record(bag):
    """
    Check the bag's /hardware_driver/motor: one message per state, paired as identify reads.

    Each duty gives its state's effort through the motor model at the driver's speed
    estimate (not recorded), so of the duty sequence shifted by -1, 0 and +1 states the
    unshifted one follows the efforts best; zero effort is zero duty nearly always (a torque
    too small for one duty step is the exception); the device's clock advances by about a
    period from state to state.
    """
    from furuta_ros.analysis.identification import _motor_volts, UNPAIRED_TAIL
    from furuta_ros.analysis.bags import load_bag
    run = load_bag(bag)
    volts, device_t, paired = _motor_volts(bag, run)
    assert len(run.t) - UNPAIRED_TAIL <= paired == len(volts) and np.all(np.abs(volts) <= 24.0)
    effort = run.applied[:paired, 0]
    assert np.mean((volts == 0.0) == (effort == 0.0)) > 0.99
    middle = slice(1, -1)
    fit = {shift: np.corrcoef(np.roll(volts, shift)[middle], effort[middle])[0, 1]
           for shift in (-1, 0, 1)}
    assert fit[0] > max(fit[-1], fit[1]), fit
    steps = np.diff(device_t)
    # Seconds a period, not microseconds: the loop's rate is the host's (median 2.15 ms in a
    # fresh-clone suite on 2026-12-24, 1.1-1.4 ms in bags of quieter runs).
    assert np.all(steps > 0.0) and 0.5e-3 < np.median(steps) < 5e-3


# The held median each controller keeps, in degrees. LQR: under 1. The dual ANN as printed sits
# at its delay margin on this rig: the loop's delay is 1-2 ms at the median and 3-5 ms at p90
# (the driver's loop_delay_*), and on the chain without DDS 2 or 3 periods of extra delay leave
# it 2.5 or 9.7 deg off upright after 15 s, oscillating, without a fault (test_hardware,
# test_the_loop_delay_and_stalls_each_controller_tolerates). So: a few degrees, not one.
HELD_MEDIAN_DEG = {'dual_ann': 1.0, 'lqr': 1.0}  # measured: 0.009-0.018, 0.059-0.068


@pytest.mark.parametrize('controller_type', ['dual_ann', 'lqr'])
def test_the_controller_balances_the_fake_robot_end_to_end(rig_factory, controller_type):
    """fake_device + hardware_driver + controller over DDS: caught from 30 deg, held upright."""
    rig = rig_factory(autostart=False, controller_type=controller_type, watch_states=False)
    rig.activate_when_watched()
    rig.wait_for_push()
    pushed = seconds(rig.truth[-1])
    rig.peer.spin_for(10.0)
    level, message, values = rig.wait_for_status(lambda s: 'loop_delay_p50_s' in s[2])
    errors = [(seconds(m) - pushed, math.degrees(abs(math.remainder(m.position[1], 2 * math.pi))))
              for m in rig.truth if seconds(m) >= pushed]
    scheduling = values['scheduling']  # SCHED_FIFO where permitted (docs/hardware.md)
    # The catch from 30 deg swings through upright and overshoots; 2 s later it is over.
    assert min(error for t, error in errors if t < 2.0) < 2.0, (scheduling, errors[:200:10])
    held = [error for t, error in errors if t > 2.0]
    # Never near a fall after the catch: the VM's stops kick it by a few degrees
    # (docs/hardware.md).
    assert max(held) < 45.0, (scheduling, errors[::50])
    # Held upright: the median over the 8 s after the catch, not over its last second (a kick
    # late in the run decides a last-second median, not this one).
    held.sort()
    print(f'{controller_type}: median {held[len(held) // 2]:.3f} deg, max {held[-1]:.2f} deg '
          f'over the 8 s after the catch; loop delay p50 {values["loop_delay_p50_s"]} s, '
          f'period {values.get("period_mean_s")} s')
    assert held[len(held) // 2] < HELD_MEDIAN_DEG[controller_type], (scheduling, errors[::25])
    assert values['faults'] == '', message
    assert float(values['loop_delay_p50_s']) < 0.005
    if scheduling.startswith('SCHED_FIFO'):  # permitted: the emulator's loop runs ahead too
        assert os.sched_getscheduler(rig.fake.popen.pid) == os.SCHED_FIFO, rig.fake.log()
        assert 'emulator loop: SCHED_FIFO, priority 45' in rig.fake.log()


def test_killing_the_controller_zeroes_the_torque(rig_factory):
    """
    The driver's 50 ms command watchdog zeroes the torque (the device's 500 ms one backs it up).

    Asserted at the device (the fake's ground truth, 100 Hz): the motor stops pushing within
    0.15 s of the kill, not counting the time the whole machine stood still (PauseProbe): the
    watchdog's 50 ms, the truth's period, and the scheduling of five busy processes on two cores.
    The watchdog runs in the driver's exchange process, so a driver node held up in its
    middleware does not hold the duty.
    """
    rig = rig_factory(autostart=False, watch_states=False)
    rig.activate_when_watched()
    rig.wait_for_push()
    kill_and_expect_zero_torque(rig, rig.controller, 0.15)  # mid-catch, at full torque
    _, message, values = rig.wait_for_status(lambda s: 'stale_command' in s[2]['warnings'])
    assert values['faults'] == '', message  # a stale command is a warning, not a fault


def test_a_frozen_encoder_latches_zero_torque_until_reset(rig_factory):
    rig = rig_factory(autostart=False)
    # Frozen from the first answer on: the controller pushes at full torque against readings
    # that never move, while the released pendulum falls.
    assert rig.peer.wait_until(lambda: len(rig.truth) > 10, 30.0)
    rig.set_fault('frozen_encoder')
    rig.activate_when_watched()
    level, message, _ = rig.wait_for_status(lambda s: 'stale_encoder' in s[1])
    assert level == 2 and 'stale_encoder' in message, rig.driver.log()
    rig.peer.spin_for(0.3)  # the states reader may be behind the diagnostics reader
    assert all(s.effort[0] == 0.0 for s in rig.states[-50:])
    rig.set_fault('none')
    assert 'stale_encoder' in rig.recover().message
    count = len(rig.states)
    # Torque flows again: the pendulum, set up again, is released by the motor's first push.
    assert rig.peer.wait_until(lambda: any(s.effort[0] != 0.0 for s in rig.states[count:]), 5.0)


def test_a_disconnect_is_a_fault_then_a_reconnect_then_a_reset(rig_factory):
    rig = rig_factory(autostart=False)
    rig.activate_when_watched()
    rig.wait_for_push()
    rig.set_fault('disconnect')
    level, message, values = rig.wait_for_status(lambda s: 'link' in s[2]['faults'])
    assert level == 2 and values['link'] == 'closed', message
    assert rig.peer.wait_until(lambda: 'fault latched: link: ' in rig.driver.log(), 5.0), (
        rig.driver.log())
    level, message, values = rig.wait_for_status(lambda s: s[2]['reconnects'] == '1', 15.0)
    assert values['link'] == 'open' and 'link' in values['faults'], rig.driver.log()
    rig.peer.spin_for(0.2)
    efforts = [s.effort[0] for s in rig.states[-20:]]
    assert all(effort == 0.0 for effort in efforts), efforts  # latched until reset
    assert 'link' in rig.recover().message
    count = len(rig.states)
    assert rig.peer.wait_until(lambda: any(s.effort[0] != 0.0 for s in rig.states[count:]), 5.0)
    assert rig.driver.poll() is None  # it never died


def test_after_a_fault_the_controller_starts_afresh_when_torque_flows_again(rig_factory):
    """
    E-stop mid-balance, the pendulum falls, is set up again, and only the driver is reset.

    The controller saw the driver apply no torque for seconds while it kept learning on the
    fallen pendulum; it starts afresh when torque flows again, without ``/controller/reset``.
    """
    rig = rig_factory(autostart=False, watch_states=False)
    rig.activate_when_watched()
    rig.wait_for_push()
    rig.peer.spin_for(3.0)
    assert rig.trigger('estop').success
    rig.peer.spin_for(2.0)  # zero torque: the pendulum falls, the law goes on learning
    rig.set_up_again()
    assert rig.trigger('reset').success
    rig.wait_for_push()
    pushed = seconds(rig.truth[-1])
    rig.peer.spin_for(8.0)
    assert 'starts afresh now that torque flows again' in rig.controller.log()
    errors = [math.degrees(abs(math.remainder(m.position[1], 2 * math.pi)))
              for m in rig.truth if seconds(m) > pushed + 2.0]
    assert max(errors) < 45.0, errors[::50]  # caught and held, as after a fresh start
    level, message, values = rig.wait_for_status(lambda s: 'faults' in s[2])
    assert values['faults'] == '', message


def test_a_runaway_arm_latches_zero_torque(rig_factory):
    rig = rig_factory(max_arm_velocity_radps=0.5)  # the catch from 30 deg moves faster
    level, message, _ = rig.wait_for_status(lambda s: 'runaway' in s[1], 30.0)
    assert level == 2, rig.driver.log()
    assert rig.peer.wait_until(lambda: 'fault latched: runaway: arm at' in rig.driver.log(),
                               5.0), rig.driver.log()
    rig.peer.spin_for(0.5)
    assert all(s.effort[0] == 0.0 for s in rig.states[-100:])
    # Recovery: the pendulum set up again, the fault cleared by ~/reset, torque flows again
    # (until the same low limit trips it once more).
    response = rig.recover()
    assert 'runaway' in response.message
    count = len(rig.states)
    assert rig.peer.wait_until(lambda: any(s.effort[0] != 0.0 for s in rig.states[count:]),
                               10.0), rig.driver.log()


def test_killing_the_driver_node_zeroes_the_torque_at_once(rig_factory):
    """Its exchange process sees the node's pipe close: zero duty, port closed, and it ends."""
    rig = rig_factory(autostart=False)
    rig.activate_when_watched()
    rig.wait_for_push()
    pid = exchange_pid(rig)
    # Mid-catch; one exchange after the kill (the device's watchdog would take 0.5 s).
    kill_and_expect_zero_torque(rig, rig.driver, 0.1)
    assert not process_alive(pid)


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_stopping_the_driver_zeroes_the_torque_then_exits_0(rig_factory, signum):
    """Ctrl-C or SIGTERM mid-catch: the driver commands zero torque before it exits, with 0."""
    rig = rig_factory(autostart=False)
    rig.activate_when_watched()
    rig.wait_for_push()
    pid = exchange_pid(rig)
    kill_and_expect_zero_torque(rig, rig.driver, 0.1, signum)
    assert rig.driver.popen.wait(5.0) == 0, rig.driver.log()[-2000:]
    assert not process_alive(pid)
    assert '[hardware_driver]: done:' in rig.driver.log()


def test_the_fake_device_honours_its_500_ms_watchdog(rig_factory):
    rig = rig_factory(autostart=False)
    rig.activate_when_watched()
    assert rig.peer.wait_until(lambda: abs(rig.truth[-1].effort[0]) > 1.0, 10.0)
    os.kill(exchange_pid(rig), signal.SIGKILL)  # mid-catch, no zero command: only the watchdog
    killed = time.time()
    rig.peer.spin_for(1.5)
    truth = torque_after(rig, killed)
    last_torque = max(t for t, effort in truth if effort != 0.0)
    # 0.5 s of the device's time; the fake leaves out its own pauses (up to ~0.1 s here).
    assert 0.4 < last_torque - killed < 0.7, truth[-60:]
    assert all(effort == 0.0 for t, effort in truth if t > killed + 0.7)
    assert rig.driver.popen.wait(5.0) == 1  # the node reports its lost loop and exits


def test_lifecycle_transitions_gate_publishing_and_torque(rig_factory):
    rig = rig_factory(autostart=False)
    assert rig.peer.wait_until(lambda: len(rig.truth) > 10, 30.0)  # the fake device is up
    rig.peer.spin_for(1.0)
    assert not rig.states  # unconfigured: no states

    def change(transition):
        return change_state(rig, transition)

    assert change(Transition.TRANSITION_CONFIGURE)
    rig.peer.spin_for(1.0)
    assert not rig.states  # inactive: exchanging with the device, publishing nothing
    assert all(m.effort[0] == 0.0 for m in rig.truth)  # and zero duty
    assert change(Transition.TRANSITION_ACTIVATE)
    assert rig.peer.wait_until(lambda: len(rig.states) > 1000, 10.0)
    assert any(s.effort[0] != 0.0 for s in rig.states)
    assert change(Transition.TRANSITION_DEACTIVATE)
    count = len(rig.truth)
    rig.peer.spin_for(0.5)
    assert rig.truth[-1].effort[0] == 0.0 and len(rig.truth) > count
    assert change(Transition.TRANSITION_CLEANUP)
    # The loop's figures come every stats_period_s: wait for one made after the cleanup.
    _, _, values = rig.wait_for_status(lambda s: s[2]['state'] == 'unconfigured'
                                       and s[2].get('link') == 'closed')
    assert values['state'] == 'unconfigured' and values['link'] == 'closed'


def test_the_estop_latches_zero_torque_until_reset(rig_factory):
    rig = rig_factory(autostart=False)
    rig.activate_when_watched()
    rig.wait_for_push()
    response = rig.trigger('estop')
    assert response.success
    pressed = time.time()
    level, message, _ = rig.wait_for_status(lambda s: 'estop' in s[2]['faults'])
    assert level == 2 and 'e-stop' in message
    rig.peer.spin_for(0.5)
    later = [s for s in rig.states if seconds(s) > pressed + 0.05]
    assert later and all(s.effort[0] == 0.0 for s in later)
    assert 'estop' in rig.recover().message
    count = len(rig.states)
    assert rig.peer.wait_until(lambda: any(s.effort[0] != 0.0 for s in rig.states[count:]), 5.0)


def test_garbage_dropped_and_truncated_answers_are_absorbed(rig_factory):
    """The fake's link faults cost exchanges, never the link: no fault, the loop goes on."""
    rig = rig_factory()
    _, _, before = rig.wait_for_status(lambda s: s[2]['state'] == 'active'
                                       and 'exchanges' in s[2], 30.0)
    for kind in ('garbage', 'drop', 'truncate'):
        rig.set_fault(kind)  # the next 3 answers
        rig.peer.spin_for(0.5)
    _, _, after = rig.wait_for_status(
        lambda s: int(s[2].get('short_answers', 0)) > int(before['short_answers']))
    assert int(after['bad_answers']) >= int(before['bad_answers']) + 1  # garbage: out of step
    assert int(after['timeouts']) >= int(before['timeouts']) + 3  # dropped
    assert int(after['short_answers']) >= int(before['short_answers']) + 1  # truncated
    assert 'link' not in after['faults'] and after['link'] == 'open'
    assert int(after['exchanges']) > int(before['exchanges']) + 500
