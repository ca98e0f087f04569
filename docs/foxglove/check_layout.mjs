// Resolve every message path of a Foxglove layout in a recorded bag with Foxglove's own readers (@mcap/core,
// @foxglove/rosmsg, @foxglove/rosmsg2-serialization). Not part of the test suite (which uses the Python mcap
// readers, test/foxglove_layout.py); to run it:
//   cd $(mktemp -d) && npm install @mcap/core@2.2.2 @foxglove/rosmsg@5.0.5 @foxglove/rosmsg2-serialization@3.1.0
//   cp <repo>/docs/foxglove/check_layout.mjs . && node check_layout.mjs <repo>/docs/foxglove/amb.json <repo>/runs/default/default.mcap
import { readFile, open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

const [layoutPath, mcapPath] = process.argv.slice(2);
const layout = JSON.parse(await readFile(layoutPath, "utf8"));
const paths = [];
for (const c of Object.values(layout.configById)) {
  for (const p of c.paths ?? []) paths.push(p.value);
  if (c.xAxisVal === "custom") paths.push(c.xAxisPath.value);
  if (c.topicPath) paths.push(c.topicPath);
}
const fh = await open(mcapPath, "r");
const readable = { size: async () => BigInt((await fh.stat()).size),
  read: async (offset, length) => { const b = new Uint8Array(Number(length)); await fh.read(b, 0, Number(length), Number(offset)); return b; } };
const reader = await McapIndexedReader.Initialize({ readable });
const byTopic = new Map();
for (const ch of reader.channelsById.values()) {
  const schema = reader.schemasById.get(ch.schemaId);
  const defs = parse(new TextDecoder().decode(schema.data), { ros2: true });
  byTopic.set(ch.topic, { id: ch.id, reader: new MessageReader(defs), first: undefined });
}
for await (const m of reader.readMessages()) {
  const t = [...byTopic.entries()].find(([, v]) => v.id === m.channelId);
  if (t && t[1].first === undefined) t[1].first = t[1].reader.readMessage(m.data);
  if ([...byTopic.values()].every((v) => v.first !== undefined)) break;
}
let bad = 0;
for (const p of paths) {
  const m = p.match(/^(\/?[A-Za-z0-9_]+(?:\/[A-Za-z0-9_]*)*)((?:\.[A-Za-z0-9_]+)*)$/);
  const entry = byTopic.get(m[1]);
  let v = entry?.first;
  for (const f of m[2].split(".").filter(Boolean)) v = v?.[f];
  const ok = entry !== undefined && v !== undefined;
  if (!ok) bad++;
  console.log(`${ok ? "ok " : "BAD"} ${p} = ${typeof v === "bigint" ? v.toString() : JSON.stringify(v, (k, x) => typeof x === "bigint" ? x.toString() : x)}`);
}
console.log(`${paths.length - bad} of ${paths.length} paths resolved`);
process.exit(bad ? 1 : 0);
