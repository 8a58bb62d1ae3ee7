#!/usr/bin/env node
// Decode every message of an MCAP file as Foxglove does: @mcap/core's indexed reader, the
// schema text parsed by @foxglove/rosmsg (ROS 2 flavour), the CDR by
// @foxglove/rosmsg2-serialization's MessageReader. Prints one JSON object per topic:
// {schema, count, errors, firstError, trailing, trailingBytes, digest}, where `trailing`
// counts messages with bytes left after the decode (MessageReader.lastReadHadTrailingBytes)
// and `digest` summarises every decoded leaf (numbers, NaNs, string length) so a test can
// compare the values with another decoder's. Usage: node decode_bag.js FILE.mcap
"use strict";

const fs = require("node:fs/promises");
const { McapIndexedReader } = require("@mcap/core");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");

class FileReadable {
  constructor(handle, size) {
    this.handle = handle;
    this.bytes = size;
  }
  async size() {
    return BigInt(this.bytes);
  }
  async read(offset, length) {
    const out = new Uint8Array(Number(length));
    await this.handle.read(out, 0, out.length, Number(offset));
    return out;
  }
}

function digestOf(value, acc) {
  if (value === null || value === undefined) return acc;
  if (typeof value === "number" || typeof value === "bigint" || typeof value === "boolean") {
    const x = Number(value);
    acc.numbers += 1;
    if (Number.isNaN(x)) acc.nan += 1;
    else acc.sum += x;
  } else if (typeof value === "string") {
    acc.strings += 1;
    acc.chars += value.length;
  } else if (ArrayBuffer.isView(value) || Array.isArray(value)) {
    for (const item of value) digestOf(item, acc);
  } else if (typeof value === "object") {
    for (const key of Object.keys(value)) digestOf(value[key], acc);
  }
  return acc;
}

async function main(path) {
  const handle = await fs.open(path, "r");
  const { size } = await handle.stat();
  const reader = await McapIndexedReader.Initialize({ readable: new FileReadable(handle, size) });
  const readers = new Map();
  const topics = {};
  for await (const message of reader.readMessages({ validateCrcs: true })) {
    const channel = reader.channelsById.get(message.channelId);
    const schema = reader.schemasById.get(channel.schemaId);
    let entry = topics[channel.topic];
    if (entry === undefined) {
      if (channel.messageEncoding !== "cdr" || schema.encoding !== "ros2msg") {
        throw new Error(`${channel.topic}: ${channel.messageEncoding}/${schema.encoding}, ` +
                        "expected cdr/ros2msg");
      }
      const text = new TextDecoder().decode(schema.data);
      readers.set(channel.id, new MessageReader(parse(text, { ros2: true })));
      entry = topics[channel.topic] = {
        schema: schema.name, count: 0, errors: 0, firstError: null, trailing: 0,
        trailingBytes: 0, digest: { numbers: 0, nan: 0, sum: 0, strings: 0, chars: 0 } };
    }
    entry.count += 1;
    const msgReader = readers.get(channel.id);
    try {
      const decoded = msgReader.readMessage(message.data);
      digestOf(decoded, entry.digest);
      if (msgReader.lastReadHadTrailingBytes()) {
        entry.trailing += 1;
        entry.trailingBytes = Math.max(entry.trailingBytes,
                                       message.data.byteLength - msgReader.lastReadByteLength());
      }
    } catch (err) {
      entry.errors += 1;
      entry.firstError = entry.firstError ?? String(err);
    }
  }
  await handle.close();
  process.stdout.write(JSON.stringify(topics) + "\n");
}

main(process.argv[2]).catch((err) => {
  process.stderr.write(`decode_bag: ${err.stack ?? err}\n`);
  process.exit(1);
});
