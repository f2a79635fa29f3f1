"""
The serial protocol of the open-hardware Furuta pendulum of Armandpl/furuta (SAMD21 firmware).

Facts (robot/firmware/firmware.ino and furuta/robot.py of that project):

- Host -> device: fixed 11-byte packets. Bytes 0-1: the start sequence ``0x10 0x02``; byte 2:
  the command: 0 = RESET (zero both encoders, motor off), 1 = STEP (byte 3: direction, a bool,
  1 = negative; bytes 4-5: little-endian uint16 duty magnitude, 0..65535 for 0..1), 2 =
  STEP_PID (two little-endian float32 from byte 3: desired motor position, desired velocity);
  the rest is zero padding. The firmware drops bytes until it sees the start sequence.
- Device -> host, after each valid packet: 23 bytes ``<ffffL?H``: motor position (rad),
  pendulum position (rad), motor velocity (rad/s), pendulum velocity (rad/s), timestamp (uint32
  microseconds), motor direction (bool), motor duty (uint16). No start sequence: the host keeps
  itself in step (flush its input, resend on a timeout) and, here, checks that the echoed
  direction and duty are the ones it sent.

Plain functions and a parser, no I/O: the driver, the fake device and the tests share them.
"""

from dataclasses import dataclass
import math
import struct

START = b'\x10\x02'
PACKET_SIZE = 11
RESET, STEP, STEP_PID = 0, 1, 2
DUTY_MAX = 65535
ANSWER = struct.Struct('<ffffL?H')
ANSWER_SIZE = ANSWER.size  # 23
_STEP = struct.Struct('<?H')
PLAUSIBLE_LIMIT = 1e5  # rad and rad/s: anything larger is bytes read out of step
# The encoders' counts per revolution (furuta/robot.py lines 26-27: motor_encoder_cpr=400,
# pendulum_encoder_cpr=5120 * 4).
MOTOR_COUNTS = 400
PENDULUM_COUNTS = 20480
STAMP_WRAP = 1 << 32  # the answer's timestamp is a uint32 of microseconds
_PID = struct.Struct('<ff')


class ProtocolError(ValueError):
    """An answer that cannot be what the device sent in reply to our packet."""


@dataclass(frozen=True)
class Command:
    """A decoded host packet: ``kind`` and, by kind, direction/duty or position/velocity."""

    kind: int
    negative: bool = False
    duty: int = 0
    position: float = 0.0
    velocity: float = 0.0


@dataclass(frozen=True)
class Answer:
    """A decoded device answer, in device units and conventions."""

    motor_position: float
    pendulum_position: float
    motor_velocity: float
    pendulum_velocity: float
    timestamp_us: int
    negative: bool
    duty: int


def _packet(kind, body=b''):
    return (START + bytes([kind]) + body).ljust(PACKET_SIZE, b'\x00')


def pack_reset():
    """Return the RESET packet."""
    return _packet(RESET)


def pack_step(negative, duty):
    """Return a STEP packet: ``negative`` direction, ``duty`` in 0..65535."""
    if not 0 <= duty <= DUTY_MAX or int(duty) != duty:
        raise ValueError(f'duty must be an integer in 0..{DUTY_MAX}, got {duty!r}')
    return _packet(STEP, _STEP.pack(bool(negative), int(duty)))


def pack_step_pid(position, velocity):
    """Return a STEP_PID packet (the firmware's own motor PID to this position and velocity)."""
    return _packet(STEP_PID, _PID.pack(position, velocity))


def duty_of(fraction):
    """Return (negative, duty) for a signed duty fraction in [-1, 1] (clipped)."""
    fraction = max(-1.0, min(1.0, fraction))
    return fraction < 0.0, int(round(abs(fraction) * DUTY_MAX))


def fraction_of(negative, duty):
    """Return the signed duty fraction of (negative, duty)."""
    return (-duty if negative else duty) / DUTY_MAX


def parse_command(packet):
    """Decode one 11-byte packet that starts with the start sequence."""
    if len(packet) != PACKET_SIZE or packet[:2] != START:
        raise ProtocolError(f'not a packet: {bytes(packet)!r}')
    kind = packet[2]
    if kind == STEP:
        negative, duty = _STEP.unpack_from(packet, 3)
        return Command(STEP, negative=negative, duty=duty)
    if kind == STEP_PID:
        position, velocity = _PID.unpack_from(packet, 3)
        return Command(STEP_PID, position=position, velocity=velocity)
    if kind == RESET:
        return Command(RESET)
    raise ProtocolError(f'unknown command type {kind}')


def pack_answer(answer):
    """Return the 23 bytes of an answer."""
    return ANSWER.pack(answer.motor_position, answer.pendulum_position, answer.motor_velocity,
                       answer.pendulum_velocity, answer.timestamp_us & 0xFFFFFFFF,
                       answer.negative, answer.duty)


def parse_answer(data, sent=None):
    """
    Decode 23 answer bytes; check them against the command ``sent`` when given.

    The answer carries no start sequence, so a host that lost step reads the tail of one answer
    and the head of the next: its floats are then garbage. What the host knows it sent (the
    direction and duty the device echoes, a bool byte that must be 0 or 1) catches that.
    """
    if len(data) != ANSWER_SIZE:
        raise ProtocolError(f'answer of {len(data)} bytes, expected {ANSWER_SIZE}')
    if data[20] not in (0, 1):
        raise ProtocolError(f'direction byte {data[20]} is not a bool: out of step')
    answer = Answer(*ANSWER.unpack(data))
    values = (answer.motor_position, answer.pendulum_position, answer.motor_velocity,
              answer.pendulum_velocity)
    if not all(math.isfinite(v) for v in values):
        raise ProtocolError(f'non-finite values {values}: out of step')
    if not all(abs(v) < PLAUSIBLE_LIMIT for v in values):
        raise ProtocolError(f'implausible values {values}: out of step')
    if sent is not None and sent.kind == STEP and (
            answer.duty != sent.duty or answer.negative != sent.negative):
        # The packet answered has just set the duty (and fed the watchdog): the echo is exact.
        raise ProtocolError(f'echo {answer.negative:d}/{answer.duty} does not match the sent '
                            f'{sent.negative:d}/{sent.duty}: out of step')
    return answer


class PacketParser:
    """
    The firmware's reading side: bytes in, complete valid packets out.

    Bytes before a start sequence are dropped, as the firmware drops them; a packet with an
    unknown command type is dropped whole and counted.
    """

    def __init__(self):
        self._buffer = bytearray()
        self.dropped_bytes = 0
        self.bad_packets = 0

    def feed(self, data):
        """Add received bytes; return the list of Commands they completed."""
        self._buffer += data
        commands = []
        while True:
            start = self._buffer.find(START)
            if start < 0:
                # Keep a trailing 0x10: it may be the first half of a start sequence.
                keep = 1 if self._buffer[-1:] == START[:1] else 0
                self.dropped_bytes += len(self._buffer) - keep
                del self._buffer[:len(self._buffer) - keep]
                return commands
            self.dropped_bytes += start
            del self._buffer[:start]
            if len(self._buffer) < PACKET_SIZE:
                return commands
            packet = bytes(self._buffer[:PACKET_SIZE])
            del self._buffer[:PACKET_SIZE]
            try:
                commands.append(parse_command(packet))
            except ProtocolError:
                self.bad_packets += 1
