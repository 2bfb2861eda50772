// Independent MCAP reader (npm @mcap/core) for riskpilot's cross-implementation checks.
// Usage: node read_mcap.mjs FILE.mcap [--salvage]
// Prints one JSON object: {mode, messages, topics: {topic: count}, statistics_message_count, json_errors}.
// mode "indexed": the file has a valid footer/summary and was read through McapIndexedReader.
// mode "salvage": the indexed read failed (truncated file) or --salvage was given; records were
// streamed with McapStreamReader up to the cut.  Exit status 1 with a message on stderr on failure.
import { open, readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers, protobufFromBinaryDescriptor } from "@mcap/support";

const path = process.argv[2];
const forceSalvage = process.argv.includes("--salvage");
if (!path) {
  console.error("usage: node read_mcap.mjs FILE.mcap [--salvage]");
  process.exit(2);
}
const decompressHandlers = await loadDecompressHandlers();
const decoder = new TextDecoder();

function decode(encoding, schema, data, types, channelId) {
  if (encoding === "json") return JSON.parse(decoder.decode(data));
  if (encoding === "protobuf" && types[channelId]) return types[channelId].decode(data);
  return null;
}

async function indexed() {
  const fh = await open(path, "r");
  try {
    const r = await McapIndexedReader.Initialize({ readable: new FileHandleReadable(fh), decompressHandlers });
    const types = {};
    for (const [id, ch] of r.channelsById) {
      const s = r.schemasById.get(ch.schemaId);
      if (s?.encoding === "protobuf") types[id] = protobufFromBinaryDescriptor(s.data).lookupType(s.name);
    }
    const topics = {};
    let n = 0;
    let jsonErrors = 0;
    for await (const m of r.readMessages()) {
      const ch = r.channelsById.get(m.channelId);
      n++;
      topics[ch.topic] = (topics[ch.topic] ?? 0) + 1;
      try {
        decode(ch.messageEncoding, r.schemasById.get(ch.schemaId), m.data, types, m.channelId);
      } catch {
        jsonErrors++;
      }
    }
    return {
      mode: "indexed",
      messages: n,
      topics,
      statistics_message_count: r.statistics ? Number(r.statistics.messageCount) : null,
      json_errors: jsonErrors,
    };
  } finally {
    await fh.close();
  }
}

async function salvage() {
  const bytes = await readFile(path);
  const magic = [0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a];
  if (bytes.length < magic.length || magic.some((b, i) => bytes[i] !== b)) {
    throw new Error("not an MCAP file (no MCAP magic at the start)");
  }
  const sr = new McapStreamReader({ decompressHandlers });
  sr.append(bytes);
  const channels = new Map();
  const topics = {};
  let n = 0;
  let jsonErrors = 0;
  for (let rec; (rec = sr.nextRecord()); ) {
    if (rec.type === "Channel") channels.set(rec.id, rec);
    if (rec.type === "Message") {
      const ch = channels.get(rec.channelId);
      const topic = ch?.topic ?? `#${rec.channelId}`;
      n++;
      topics[topic] = (topics[topic] ?? 0) + 1;
      if (ch?.messageEncoding === "json") {
        try {
          JSON.parse(decoder.decode(rec.data));
        } catch {
          jsonErrors++;
        }
      }
    }
  }
  return { mode: "salvage", messages: n, topics, statistics_message_count: null, json_errors: jsonErrors };
}

try {
  let out;
  if (forceSalvage) out = await salvage();
  else {
    try {
      out = await indexed();
    } catch (e) {
      out = await salvage();
      out.indexed_error = String(e?.message ?? e);
    }
  }
  console.log(JSON.stringify(out));
} catch (e) {
  console.error(`read_mcap: ${path}: ${e?.message ?? e}`);
  process.exit(1);
}
