"""
The real ROS 2 tools for the tests: ``ros2``, ``ros2 launch`` and colcon, as a user runs them.

They are found on PATH (a sourced ROS 2 install) or in the environment file that
``$FURUTA_ROS2_ENV`` names (``make test`` sets it to ``.venv/ros2tools.env``, the offline bundle
of ``../shared/ros2tools``, installed by the Makefile). Without either, the tests that need
them fail and say why.
"""

import os
import shutil
import signal
import subprocess
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENV_VARIABLE = 'FURUTA_ROS2_ENV'
# What a clean start and stop never prints.
UNCLEAN = ('Traceback', '[FATAL]', 'Failed to publish log message', 'context is invalid',
           'publish after', 'ExternalShutdownException', '[WARN] stop:')


def require(why_not):
    """
    Fail the test with ``why_not``: a tool it needs is missing.

    The project's set-up always has them: ``make test`` installs the ros2tools bundle and
    test/mcap_js, and ``../shared`` (the bundle, the golden bags, rosdep-check) is beside every
    checkout, CI's included. A missing one is a broken set-up, never a reason for a test not
    to run, so the test fails and says what is missing.
    """
    import pytest
    pytest.fail(f'cannot run this test: {why_not}')


def _sourced(script, base):
    out = subprocess.run(['bash', '-c', f'. "{script}" >/dev/null && env -0'], env=base,
                         capture_output=True, timeout=60, check=True)
    pairs = (item.split('=', 1) for item in out.stdout.decode().split('\0') if '=' in item)
    return dict(pairs)


def ros2_environment():
    """Return (environment with ``ros2`` on PATH, None) or (None, why not)."""
    if shutil.which('ros2'):
        return dict(os.environ), None
    script = os.environ.get(ENV_VARIABLE)
    if not script:
        return None, (f'no ros2 on PATH and ${ENV_VARIABLE} unset: source a ROS 2 Jazzy '
                      'install, or install ../shared/ros2tools (make test does)')
    if not os.path.isfile(script):
        return None, f'${ENV_VARIABLE}={script} does not exist'
    env = _sourced(script, dict(os.environ))
    if not shutil.which('ros2', path=env.get('PATH')):
        return None, f'no ros2 on PATH after sourcing {script}'
    return env, None


def colcon_build(env, work):
    """Copy the package into ``work/src``, ``colcon build`` it; return the sourced env."""
    source = os.path.join(work, 'src', 'furuta_ros')
    ignore = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', 'out',
                                    '__pycache__', '*.egg-info')
    shutil.copytree(ROOT, source, ignore=ignore)
    out = subprocess.run(['colcon', 'build'], cwd=work, env=env, capture_output=True,
                         text=True, timeout=600)
    if out.returncode != 0:
        raise AssertionError(out.stdout + out.stderr)
    # What the README tells the user to source (colcon-bash writes it).
    return _sourced(os.path.join(work, 'install', 'setup.bash'), env)


class Command:
    """A ``ros2 ...`` command started as a user types it, in its own process group."""

    def __init__(self, args, env, log_path, cwd=None):
        self.args = args
        self.log_path = log_path
        self._log = open(log_path, 'w', encoding='utf-8')
        # A session of its own: the test's signals reach this command and its children only,
        # the way a terminal's Ctrl-C reaches its foreground process group.
        self.popen = subprocess.Popen(args, env=env, cwd=cwd, stdout=self._log,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                      start_new_session=True)

    def wait(self, timeout_s):
        """Wait for the command to end by itself; return its exit code (None: still running)."""
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def interrupt(self, signum=signal.SIGINT, group=True):
        """Send ``signum`` (to the whole group, as a terminal's Ctrl-C); return when it was."""
        sent = time.monotonic()
        if group:
            os.killpg(self.popen.pid, signum)
        else:
            self.popen.send_signal(signum)
        return sent

    def kill(self):
        """SIGKILL whatever of the group is left (the test's own processes only)."""
        try:
            os.killpg(self.popen.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.popen.wait()

    def output(self):
        """Return what the command printed so far."""
        self._log.flush()
        with open(self.log_path, encoding='utf-8', errors='replace') as handle:
            return handle.read()

    def close(self):
        """Kill what is left and close the log."""
        if self.popen.poll() is None:
            self.kill()
        self._log.close()


def unclean_lines(text):
    """Return the lines of ``text`` that a clean run never prints."""
    return [line for line in text.splitlines() if any(mark in line for mark in UNCLEAN)]


def ros2(env, *args, timeout_s=60):
    """Run ``ros2 ARGS`` to its end; return the CompletedProcess."""
    return subprocess.run(['ros2', *args], env=env, capture_output=True, text=True,
                          timeout=timeout_s)
