// Decode every message of an MCAP bag as the Foxglove app does: @mcap/core's indexed reader
// with @mcap/support's decompression (zstd), each channel's ros2msg schema parsed by
// @foxglove/rosmsg and its CDR messages read by @foxglove/rosmsg2-serialization.
// Usage: node decode.mjs BAG.mcap [TOPIC ...]   (topics: which to count; default all)
// Prints one JSON line: {"topics": {topic: {"messages": n, "decoded": n}}, "errors": [...],
// "markers": {...}} and exits 1 if any message failed to decode.
import { open } from 'node:fs/promises';
import { McapIndexedReader } from '@mcap/core';
import { loadDecompressHandlers } from '@mcap/support';
import { parse } from '@foxglove/rosmsg';
import { MessageReader } from '@foxglove/rosmsg2-serialization';

const [path, ...wanted] = process.argv.slice(2);
if (!path) {
  console.error('usage: node decode.mjs BAG.mcap [TOPIC ...]');
  process.exit(2);
}
const file = await open(path, 'r');
const readable = {
  size: async () => BigInt((await file.stat()).size),
  read: async (offset, length) => {
    const buffer = new Uint8Array(Number(length));
    await file.read(buffer, 0, Number(length), Number(offset));
    return buffer;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable, decompressHandlers: await loadDecompressHandlers(),
});
const readers = new Map();
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  if (schema.encoding !== 'ros2msg' || channel.messageEncoding !== 'cdr') {
    throw new Error(`${channel.topic}: schema ${schema.encoding}, messages ${channel.messageEncoding}`);
  }
  const definition = parse(new TextDecoder().decode(schema.data), { ros2: true });
  readers.set(id, { topic: channel.topic, reader: new MessageReader(definition) });
}
const topics = {};
const errors = [];
const markers = { arrays: 0, markers: 0, namespaces: new Set(), frames: new Set() };
for await (const message of reader.readMessages()) {
  const { topic, reader: messageReader } = readers.get(message.channelId);
  if (wanted.length && !wanted.includes(topic)) continue;
  const count = (topics[topic] ??= { messages: 0, decoded: 0 });
  count.messages += 1;
  try {
    const decoded = messageReader.readMessage(message.data);
    count.decoded += 1;
    if (topic.endsWith('/visualization/markers')) {
      markers.arrays += 1;
      for (const marker of decoded.markers) {
        markers.markers += 1;
        markers.namespaces.add(marker.ns);
        markers.frames.add(marker.header.frame_id);
        const stamp = BigInt(marker.header.stamp.sec) * 1000000000n
          + BigInt(marker.header.stamp.nanosec);
        if (stamp !== message.logTime) {
          throw new Error(`marker ${marker.ns} stamped ${stamp}, logged at ${message.logTime}`);
        }
      }
    }
  } catch (error) {
    errors.push(`${topic} at ${message.logTime}: ${error.message}`);
  }
}
await file.close();
console.log(JSON.stringify({
  topics, errors: errors.slice(0, 20), error_count: errors.length,
  markers: { ...markers, namespaces: [...markers.namespaces].sort(), frames: [...markers.frames] },
}));
process.exit(errors.length ? 1 : 0);
