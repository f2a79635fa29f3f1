"""`furuta-ros analyze`: bags from an independent writer, and clear errors for bad bags."""

import subprocess
import sys

from furuta_ros.analysis.analyze import analyze
from furuta_ros.bag.reader import BagError
from furuta_ros.bag.writer import BagWriter
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.unit


def _rosbags_bag(path, count=2000):
    """Write a rosbag2-layout MCAP bag with the rosbags library: a decaying pendulum angle."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    joint_state = store.types['sensor_msgs/msg/JointState']
    header = store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/joint_states', joint_state.__msgtype__,
                                           typestore=store)
        for k in range(count):
            t = k * 1e-3
            msg = joint_state(
                header=header(stamp=stamp(sec=int(t), nanosec=int(round((t % 1) * 1e9))),
                              frame_id=''),
                name=['arm_joint', 'pendulum_joint'],
                position=np.array([0.0, 0.5 * np.exp(-t / 0.2)]),
                velocity=np.array([0.0, 0.0]), effort=np.array([0.2, 0.0]))
            writer.write(connection, k * 1000000, store.serialize_cdr(msg, msg.__msgtype__))


@pytest.mark.simulation
def test_a_bag_from_an_independent_writer_is_analysed(tmp_path):
    bag = tmp_path / 'theirs'
    _rosbags_bag(bag)
    (row,) = analyze(str(bag), str(tmp_path / 'out'))
    assert not row['fell'] and row['max_deviation_from_offline_rad'] is None
    assert row['peak_u_nm'] == pytest.approx(0.2)
    # 2 % of 0.5 rad is reached at 0.2 ln(50) s = 0.782 s.
    assert row['settling_time_s'] == pytest.approx(0.2 * np.log(50.0), abs=2e-3)


def test_bad_bags_are_clear_errors(tmp_path):
    with pytest.raises(BagError, match='no bag'):
        analyze(str(tmp_path / 'missing'), str(tmp_path / 'out'))
    no_states = tmp_path / 'no_states'
    writer = BagWriter(str(no_states))
    writer.add_topic('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray')
    writer.write('/effort_controller/commands', serialize_message(Float64MultiArray(data=[1.0])),
                 1)
    writer.close()
    with pytest.raises(BagError, match='no /joint_states'):
        analyze(str(no_states), str(tmp_path / 'out'))
    wrong = tmp_path / 'wrong_type'
    writer = BagWriter(str(wrong))
    writer.add_topic('/joint_states', 'std_msgs/msg/Float64MultiArray')
    writer.write('/joint_states', serialize_message(Float64MultiArray(data=[1.0])), 1)
    writer.close()
    with pytest.raises(BagError, match='not sensor_msgs/msg/JointState'):
        analyze(str(wrong), str(tmp_path / 'out'))
    empty = tmp_path / 'empty'
    writer = BagWriter(str(empty))
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    writer.close()
    with pytest.raises(BagError, match='no messages'):
        analyze(str(empty), str(tmp_path / 'out'))
    theirs = tmp_path / 'cut'
    _rosbags_bag(theirs, count=20000)
    mcap_file = next(theirs.glob('*.mcap'))
    mcap_file.write_bytes(mcap_file.read_bytes()[:200000])
    with pytest.raises(BagError, match='repair'):
        analyze(str(theirs), str(tmp_path / 'out'))


@pytest.mark.package
def test_cli_reports_errors_with_exit_code_2(tmp_path):
    out = subprocess.run([sys.executable, '-m', 'furuta_ros.cli', 'analyze',
                          str(tmp_path / 'nothing'), '--out', str(tmp_path / 'o')],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and 'no bag' in out.stderr
