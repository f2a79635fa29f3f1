"""
A serial port in raw mode (termios, no pyserial), and the host's side of the exchange.

``SerialLink`` opens a tty (``/dev/ttyACM0`` or a pseudo-terminal behind a symlink alike) at
921600 baud, raw, and reads with timeouts through ``select``. ``DeviceClient`` does one exchange
as the protocol wants it: flush what is waiting (a late answer of an earlier exchange would put
us out of step), send the packet, read exactly one answer within the timeout, check it against
what was sent. Any failure of the port itself raises LinkError: the driver reconnects.
"""

import os
import select
import termios
import time
import tty

from . import protocol

BAUD = 921600
MAX_STAMP_STEP_US = 10_000_000  # answers further apart than 10 s belong to another run
# A new device clock counts microseconds at the host's rate. Bytes read one out of step put a
# timestamp's bytes 8 bits up or down: 256 times too fast or too slow.
CLOCK_RATE_RANGE = (0.25, 4.0)
NEW_CLOCK_SPAN_S = 0.02


class LinkError(OSError):
    """The port failed: closed, unplugged, or not a tty."""


def _baud_constant(baud):
    name = f'B{baud}'
    if not hasattr(termios, name):
        raise LinkError(f'baud rate {baud} is not supported by termios here')
    return getattr(termios, name)


class SerialLink:
    """A raw serial port: ``write``, ``read_exact`` with a timeout, ``flush_input``."""

    def __init__(self, path, baud=BAUD):
        self.path = path
        try:
            self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as error:
            raise LinkError(f'cannot open {path}: {error.strerror}') from error
        try:
            tty.setraw(self.fd)
            attributes = termios.tcgetattr(self.fd)
            speed = _baud_constant(baud)
            attributes[4] = attributes[5] = speed  # ispeed, ospeed
            termios.tcsetattr(self.fd, termios.TCSANOW, attributes)
            termios.tcflush(self.fd, termios.TCIOFLUSH)
        except (termios.error, OSError) as error:
            os.close(self.fd)
            raise LinkError(f'{path} is not a usable serial port: {error}') from error

    def write(self, data, timeout_s=0.1):
        """Write all of ``data``; a device that reads nothing for ``timeout_s`` is dead."""
        view = memoryview(data)
        deadline = time.monotonic() + timeout_s
        while view:
            try:
                written = os.write(self.fd, view)
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise LinkError(f'{self.path} takes no more bytes') from None
                select.select([], [self.fd], [], 0.01)
                continue
            except OSError as error:
                raise LinkError(f'write to {self.path} failed: {error.strerror}') from error
            view = view[written:]

    def read_exact(self, size, timeout_s):
        """Return ``size`` bytes, or fewer if the timeout passes first."""
        data = bytearray()
        deadline = time.monotonic() + timeout_s
        while len(data) < size:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                break
            try:
                ready, _, _ = select.select([self.fd], [], [], remaining)
                if not ready:
                    break
                chunk = os.read(self.fd, size - len(data))
            except BlockingIOError:
                continue
            except OSError as error:
                raise LinkError(f'read from {self.path} failed: {error.strerror}') from error
            if not chunk:
                raise LinkError(f'{self.path} was closed by the device')
            data += chunk
        return bytes(data)

    def flush_input(self):
        """Discard everything received and not read yet."""
        try:
            termios.tcflush(self.fd, termios.TCIFLUSH)
        except (termios.error, OSError) as error:
            raise LinkError(f'flush of {self.path} failed: {error}') from error

    def close(self):
        """Close the port (idempotent)."""
        if self.fd is not None:
            try:
                os.close(self.fd)
            except OSError:
                pass
            self.fd = None


class DeviceClient:
    """
    The host's exchanges with the device over a SerialLink, with counts of what went wrong.

    ``exchange`` returns the Answer, or None after a timeout, a short answer or an answer that
    fails the checks (the counts say which); the caller simply goes on with the next exchange.
    """

    def __init__(self, link, timeout_s=0.005):
        self.link = link
        self.timeout_s = timeout_s
        self.exchanges = 0
        self.timeouts = 0
        self.short_answers = 0
        self.bad_answers = 0
        self.last_error = ''
        self._last_stamp = None  # (stamp, sent, read) of the last answer taken
        self._new_clock = []  # (stamp, sent, read) of refused answers counting in step

    def exchange(self, packet, sent=None):
        """Send one packet, return its checked Answer or None."""
        self.exchanges += 1
        self.link.flush_input()
        sent_s = time.monotonic()
        self.link.write(packet)
        data = self.link.read_exact(protocol.ANSWER_SIZE, self.timeout_s)
        if len(data) < protocol.ANSWER_SIZE:
            if data:
                self.short_answers += 1
                self.last_error = f'short answer: {len(data)} of {protocol.ANSWER_SIZE} bytes'
            else:
                self.timeouts += 1
                self.last_error = f'no answer within {self.timeout_s * 1e3:g} ms'
            return None
        try:
            answer = protocol.parse_answer(data, sent)
            self._check_stamp(answer.timestamp_us, sent_s, time.monotonic())
        except protocol.ProtocolError as error:
            self.bad_answers += 1
            self.last_error = str(error)
            return None
        return answer

    def _check_stamp(self, stamp_us, sent_s, received_s):
        """
        Raise ProtocolError unless the device clock moved forward, and no faster than the host's.

        Answers shifted by a byte, which can pass every other check at zero duty, carry a
        stamp 256 times too large or too small. A device that rebooted starts its clock
        again: its clock is taken once the refused answers have counted forward at the host's
        rate (CLOCK_RATE_RANGE) for NEW_CLOCK_SPAN_S. The host knows when the device stamped
        an answer only to within the exchange, from sending the packet to reading the answer
        (``sent_s``, ``received_s``): a host held up between the device's answer and its read
        must not make the next answer's step look too fast.
        """
        window = (stamp_us, sent_s, received_s)
        last = self._last_stamp
        if last is None or _in_step(last, window):
            self._accept_clock(window)
            return
        candidates = self._new_clock
        if candidates and not _in_step(candidates[-1], window):
            candidates.clear()
        candidates.append(window)
        if _counts_at_host_rate(candidates[0], candidates[-1]):
            self._accept_clock(window)
            return
        raise protocol.ProtocolError(f'device clock went from {last[0]} to {stamp_us} us: '
                                     'out of step')

    def _accept_clock(self, window):
        self._new_clock = []
        self._last_stamp = window


# The firmware stamps an answer in its loop pass before the packet arrives (firmware.ino:
# the answer carries the previous pass's state), and the host reads it up to about a
# millisecond after.
READ_SLACK_US = 1000.0


def _in_step(earlier, later):
    """
    Return True if the device clock can go from ``earlier`` to ``later``.

    Each is (stamp us, host time the packet was sent, host time its answer was read); the
    device can have counted at most from the earlier packet's sending to the later answer's
    reading.
    """
    step_us = (later[0] - earlier[0]) % 2 ** 32
    wall_us = max(0.0, (later[2] - earlier[1]) * 1e6)
    return 0 < step_us < min(MAX_STAMP_STEP_US, CLOCK_RATE_RANGE[1] * wall_us + READ_SLACK_US)


def _counts_at_host_rate(first, last):
    """Return True if the windows ``first`` to ``last`` span a new clock at the host's rate."""
    shortest_us = (last[1] - first[2]) * 1e6  # from the first read to the last send
    if shortest_us < NEW_CLOCK_SPAN_S * 1e6:
        return False
    longest_us = (last[2] - first[1]) * 1e6
    step_us = (last[0] - first[0]) % 2 ** 32
    low, high = CLOCK_RATE_RANGE
    return low * shortest_us - READ_SLACK_US <= step_us <= high * longest_us + READ_SLACK_US


def open_pty(link_path):
    """
    Open a pseudo-terminal pair in raw mode; point the symlink ``link_path`` at its slave.

    :return: (master fd, slave fd, slave path). The slave stays open here so that the master
        does not read EIO between two opens of the driver.
    """
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    slave_path = os.ttyname(slave)
    temporary = f'{link_path}.{os.getpid()}.tmp'
    if os.path.lexists(temporary):
        os.unlink(temporary)
    os.symlink(slave_path, temporary)
    os.replace(temporary, link_path)  # atomic: a driver never sees a half-made link
    return master, slave, slave_path
