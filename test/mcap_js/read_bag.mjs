// Read MCAP files with Foxglove's libraries, as Foxglove Studio does, and print JSON:
// per topic the message count, and per JointState topic every message decoded from its schema.
//   node read_bag.mjs FILE.mcap [FILE.mcap ...]
// Chunk CRCs are validated; any error ends the process with a message and exit code 1.
import { open } from 'node:fs/promises';
import { McapIndexedReader } from '@mcap/core';
import { parse } from '@foxglove/rosmsg';
import { MessageReader } from '@foxglove/rosmsg2-serialization';

function readable(handle, size) {
  return {
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const buffer = new Uint8Array(Number(length));
      await handle.read(buffer, 0, Number(length), Number(offset));
      return buffer;
    },
  };
}

const counts = {};
const jointStates = {};
let profile = null;
for (const path of process.argv.slice(2)) {
  const handle = await open(path, 'r');
  const { size } = await handle.stat();
  const reader = await McapIndexedReader.Initialize({ readable: readable(handle, size) });
  profile = reader.header.profile;
  const decoders = new Map();
  for (const [id, channel] of reader.channelsById) {
    const schema = reader.schemasById.get(channel.schemaId);
    if (schema?.encoding === 'ros2msg' && channel.messageEncoding === 'cdr') {
      const text = new TextDecoder().decode(schema.data);
      decoders.set(id, { topic: channel.topic, type: schema.name,
                         reader: new MessageReader(parse(text, { ros2: true })) });
    }
  }
  for await (const message of reader.readMessages({ validateCrcs: true })) {
    const decoder = decoders.get(message.channelId);
    const topic = decoder ? decoder.topic : reader.channelsById.get(message.channelId).topic;
    counts[topic] = (counts[topic] ?? 0) + 1;
    if (decoder?.type === 'sensor_msgs/msg/JointState') {
      const state = decoder.reader.readMessage(message.data);
      (jointStates[topic] ??= []).push({
        log_time: message.logTime.toString(), sec: state.header.stamp.sec,
        nanosec: state.header.stamp.nanosec, name: state.name,
        position: Array.from(state.position), velocity: Array.from(state.velocity) });
    }
  }
  await handle.close();
}
process.stdout.write(JSON.stringify({ profile, counts, joint_states: jointStates }));
