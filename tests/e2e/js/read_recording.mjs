// A foreign reader of a vorloop recording: the MCAP library of the MCAP project (@mcap/core) and
// Foxglove's OMG IDL CDR decoder (@foxglove/omgidl-serialization, with the IDL text found in the
// file as the schema, as Foxglove does). Checks the CRCs and the summary, decodes one JointState
// and one BrainOutput and compares them with cycles.csv. Exit 0 if all holds, 1 otherwise.
//
//   node read_recording.mjs REC CYCLES_CSV TRIALS WINDOWS_PER_TRIAL
import { readFileSync } from "node:fs";
import { crc32 } from "@foxglove/crc";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { parseIDL } from "@foxglove/omgidl-parser";
import { MessageReader } from "@foxglove/omgidl-serialization";
import { decompress } from "fzstd";

const [rec, cyclesCsv, trialsArg, wptArg] = process.argv.slice(2);
const trials = Number(trialsArg), wpt = Number(wptArg);
const windows = trials * wpt;
let failures = 0;
function check(ok, what) {
  console.log(`${ok ? "ok  " : "FAIL"} ${what}`);
  if (!ok) failures++;
}

const bytes = new Uint8Array(readFileSync(rec));
const decompressHandlers = { zstd: (buf, size) => decompress(buf, new Uint8Array(Number(size))) };

// 1. Every record in file order, with every chunk's CRC checked; Data End's CRC by hand.
const stream = new McapStreamReader({ validateCrcs: true, decompressHandlers });
stream.append(bytes);
const counts = {};
let dataEnd, offsetOfDataEnd = -1;
for (let r; (r = stream.nextRecord()) !== undefined; ) {
  counts[r.type] = (counts[r.type] ?? 0) + 1;
  if (r.type === "DataEnd") dataEnd = r;
}
check(stream.done(), "stream reader consumed the whole file");
check(counts.Message === windows * 5 + 1, `${counts.Message} messages (expected ${windows * 5 + 1})`);
check(dataEnd !== undefined, "Data End record present");

// 2. The summary (its CRC is checked by Initialize), statistics and indexes.
const reader = await McapIndexedReader.Initialize({
  readable: {
    size: async () => BigInt(bytes.length),
    read: async (offset, size) => bytes.subarray(Number(offset), Number(offset + size)),
  },
  decompressHandlers,
});
offsetOfDataEnd = Number(reader.dataEndOffset);
check(dataEnd.dataSectionCrc === crc32(bytes.subarray(0, offsetOfDataEnd)),
      "data section CRC matches");
check(reader.statistics.messageCount === BigInt(windows * 5 + 1), "statistics message count");
check(reader.statistics.messageEndTime === BigInt((windows - 1) * 10_000_000) ||
      reader.statistics.messageEndTime === BigInt(windows * 10_000_000),
      `statistics end time ${reader.statistics.messageEndTime}`);
check(reader.chunkIndexes.length > 0 && reader.chunkIndexes.every((c) => c.compression === "zstd"),
      `${reader.chunkIndexes.length} zstd chunks indexed`);
let provenance;
for await (const m of reader.readMetadata({ name: "provenance" })) provenance = m.metadata;
check(provenance?.get("trials") === String(trials), "provenance metadata (trials)");

// 3. Decode with the IDL text of the file's schemas.
const readers = new Map();  // channel id -> MessageReader
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  if (!schema || schema.encoding !== "omgidl") continue;
  const idl = new TextDecoder().decode(schema.data);
  readers.set(id, { topic: ch.topic, reader: new MessageReader(schema.name, parseIDL(idl)) });
}
const lines = readFileSync(cyclesCsv, "utf8").trim().split("\n");
const header = lines[0].split(",");
const row = (k) => {
  const v = lines[k + 1].split(",");
  return Object.fromEntries(header.map((h, i) => [h, Number(v[i])]));
};
const k = Math.floor(windows / 2) + 7;  // some window in the middle
const want = row(k);
let sawBody = false, sawBrain = false, sawRos = false;
for await (const m of reader.readMessages({ startTime: BigInt(k) * 10_000_000n,
                                            endTime: BigInt(k) * 10_000_000n,
                                            validateCrcs: true })) {
  const r = readers.get(m.channelId);
  if (!r) continue;
  const msg = r.reader.readMessage(m.data);
  if (r.topic === "/body/output") {
    const yaw = msg.joints.find((j) => j.joint === "neck_yaw");
    const eye = msg.joints.find((j) => j.joint === "eye_version");
    check(Number(msg.window) === k, `JointState window ${msg.window}`);
    check(yaw.position === want.p_h && yaw.velocity === want.v_h,
          `JointState neck_yaw ${yaw.position} ${yaw.velocity} = cycles.csv p_h, v_h`);
    check(eye.velocity === want.v_e, `JointState eye_version velocity ${eye.velocity} = v_e`);
    sawBody = true;
  } else if (r.topic === "/brain/output") {
    const i = msg.readout_names.indexOf("r_ag"), j = msg.readout_names.indexOf("r_an");
    check(Number(msg.window) === k, `BrainOutput window ${msg.window}`);
    check(msg.readout_values[i] === want.r_ag && msg.readout_values[j] === want.r_an,
          `BrainOutput r_ag ${msg.readout_values[i]} r_an ${msg.readout_values[j]} = cycles.csv`);
    sawBrain = true;
  } else if (r.topic === "/icub/joints") {
    const i = msg.name.indexOf("neck_yaw");
    check(msg.position[i] === want.p_h, `sensor_msgs JointState neck_yaw ${msg.position[i]}`);
    sawRos = true;
  }
}
check(sawBody && sawBrain && sawRos, `window ${k}: JointState, BrainOutput and /icub/joints decoded`);
process.exit(failures === 0 ? 0 : 1);
