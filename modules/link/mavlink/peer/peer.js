#!/usr/bin/env node
// The independent MAVLink peer of touchdown's interop test (issue 24):
// node-mavlink and mavlink-mappings, nobody here wrote them.
//
//   node peer.js encode PASSPHRASE   frames it encodes, as JSON cases on stdout
//   node peer.js decode PASSPHRASE   hex lines on stdin (touchdown's frames),
//                                    what it decodes from them as JSON on stdout
//   node peer.js table ID...         each id's CRC_EXTRA and payload lengths
//
// Field names are common.xml's (snake_case): camelCase is converted back.
'use strict';
const { MavLinkProtocolV1, MavLinkProtocolV2, MavLinkPacketSplitter, MavLinkPacketParser, MavLinkPacketSignature,
        minimal, common, ardupilotmega } = require('node-mavlink');

const REGISTRY = { ...minimal.REGISTRY, ...common.REGISTRY, ...ardupilotmega.REGISTRY };
const SIZES = { uint8_t: 1, int8_t: 1, char: 1, uint8_t_mavlink_version: 1, uint16_t: 2, int16_t: 2, uint32_t: 4,
                int32_t: 4, float: 4, uint64_t: 8, int64_t: 8, double: 8 };

const snake = (name) => name.replace(/^_/, '').replace(/([A-Z])/g, (c) => '_' + c.toLowerCase());
const plain = (v) => (typeof v === 'bigint' ? Number(v) : Array.isArray(v) ? v.map(plain) : v);

function fieldsOf(msg) {
  const out = {};
  for (const f of msg.constructor.FIELDS) out[snake(f.name)] = plain(msg[f.name]);
  return out;
}

// Distinct, exactly representable values per field; the few the receiver
// range-checks (attitudes, quaternions, states) are set by hand after.
function fill(clazz, { extensions = true } = {}) {
  const msg = new clazz();
  clazz.FIELDS.forEach((f, i) => {
    if (f.extension && !extensions) return;
    const t = f.type.replace('[]', '');
    const k = i + 1;
    let v;
    if (t === 'char') v = 'touchdown: site ' + k;
    else if (t === 'float') v = (k % 2 ? 1 : -1) * (0.25 * k + 0.5);
    else if (t === 'uint8_t' || t === 'uint8_t_mavlink_version') v = (7 * k + 3) % 200 + 1;
    else if (t === 'int8_t') v = -k;
    else if (t === 'uint16_t') v = 1000 + 37 * k;
    else if (t === 'int16_t') v = -(200 + k);
    else if (t === 'uint32_t') v = 100000 + 12345 * k;
    else if (t === 'int32_t') v = -(1000000 + 54321 * k);
    else if (t === 'uint64_t') v = BigInt(1234567890123 + k);
    else throw new Error('no filler for ' + f.type);
    if (f.length && t !== 'char') v = Array.from({ length: f.length }, () => (t === 'float' ? 0.5 : v));
    msg[f.name] = v;
  });
  return msg;
}

function cases() {
  const out = [];
  const make = (name, msg, tweak) => {
    if (tweak) tweak(msg);
    return { name, msg };
  };
  const full = [
    make('HEARTBEAT', fill(minimal.Heartbeat), (m) => { m.mavlinkVersion = 3; }),
    make('SYS_STATUS', fill(common.SysStatus)),
    make('ATTITUDE', fill(common.Attitude), (m) => { m.roll = 0.25; m.pitch = -0.5; m.yaw = 2.75; }),
    make('ATTITUDE_QUATERNION', fill(common.AttitudeQuaternion), (m) => { m.q1 = 0.5; m.q2 = -0.5; m.q3 = 0.5; m.q4 = 0.5; }),
    make('LOCAL_POSITION_NED', fill(common.LocalPositionNed)),
    make('GLOBAL_POSITION_INT', fill(common.GlobalPositionInt), (m) => { m.lat = 3767000; m.lon = 66808000; }),
    make('EXTENDED_SYS_STATE', fill(common.ExtendedSysState), (m) => { m.landedState = 2; }),
    make('HOME_POSITION', fill(common.HomePosition), (m) => { m.latitude = 3767000; m.longitude = 66808000; }),
    make('COMMAND_ACK', fill(common.CommandAck)),
    make('HIGHRES_IMU', fill(common.HighresImu)),
    make('SET_POSITION_TARGET_LOCAL_NED', fill(common.SetPositionTargetLocalNed)),
    make('SET_POSITION_TARGET_GLOBAL_INT', fill(common.SetPositionTargetGlobalInt), (m) => { m.latInt = 3767000; m.lonInt = 66808000; }),
    make('COMMAND_LONG', fill(common.CommandLong), (m) => { m.command = 21; }),
    make('LANDING_TARGET', fill(common.LandingTarget), (m) => { m.q = [0.5, 0.5, 0.5, 0.5]; }),
    make('STATUSTEXT', fill(common.StatusText), (m) => { m.severity = 4; }),
  ];
  // Payloads with trailing zeros, which MAVLink 2 truncates.
  const truncated = [
    make('COMMAND_ACK', new common.CommandAck(), (m) => { m.command = 176; m.result = 0; }),
    make('SYS_STATUS', fill(common.SysStatus, { extensions: false })),
    make('LANDING_TARGET', fill(common.LandingTarget, { extensions: false }), (m) => { m.q = [0, 0, 0, 0]; }),
    make('HEARTBEAT', new minimal.Heartbeat(), (m) => { m.type = 0; m.mavlinkVersion = 0; }),  // all zero: one byte stays
    make('STATUSTEXT', new common.StatusText(), (m) => { m.severity = 6; m.text = 'short'; }),
  ];
  let seq = 0;
  const v2 = new MavLinkProtocolV2(1, 1);
  for (const c of full) out.push({ case: 'full', ...encoded(v2, c, seq++) });
  for (const c of truncated) out.push({ case: 'truncated', ...encoded(v2, c, seq++) });
  const v1 = new MavLinkProtocolV1(1, 1);
  for (const c of full.filter((c) => ['HEARTBEAT', 'ATTITUDE', 'GLOBAL_POSITION_INT', 'COMMAND_LONG'].includes(c.name)))
    out.push({ case: 'v1', ...encoded(v1, c, seq++) });
  const signer = new MavLinkProtocolV2(1, 1, MavLinkProtocolV2.IFLAG_SIGNED);
  for (const c of [full[0], full[5]]) {
    const e = encoded(signer, c, seq++);
    const signed = signer.sign(Buffer.from(e.hex, 'hex'), 7, KEY, Date.UTC(2026, 11, 22, 12, 0, 0) + seq);
    out.push({ case: 'signed', ...e, hex: signed.toString('hex'), link_id: 7 });
  }
  return out;
}

function encoded(protocol, c, seq) {
  const buf = protocol.serialize(c.msg, seq);
  // The fields as the peer itself reads its frame back (unset fields are zeros on the wire).
  const back = protocol.data(protocol.payload(buf), c.msg.constructor);
  return { name: c.name, id: c.msg.constructor.MSG_ID, seq, hex: buf.toString('hex'), fields: fieldsOf(back) };
}

function decode(lines) {
  return new Promise((resolve) => {
    const packets = [];
    const crc_errors = [];
    const splitter = new MavLinkPacketSplitter({}, { onCrcError: () => crc_errors.push(1) });
    const parser = splitter.pipe(new MavLinkPacketParser());
    parser.on('data', (p) => {
      const clazz = REGISTRY[p.header.msgid];
      const r = { version: p.protocol.constructor.NAME === 'MAV_V2' ? 2 : 1, seq: p.header.seq, sysid: p.header.sysid,
                  compid: p.header.compid, msgid: p.header.msgid, payload_length: p.header.payloadLength,
                  signed: !!p.signature };
      if (p.signature) { r.signature_ok = p.signature.matches(KEY); r.link_id = p.signature.linkId; r.timestamp = p.signature.timestamp; }
      if (clazz) { r.name = clazz.MSG_NAME; r.fields = fieldsOf(p.protocol.data(p.payload, clazz)); }
      packets.push(r);
    });
    parser.on('end', () => resolve({ packets, crc_errors: crc_errors.length }));
    for (const l of lines) if (l.trim()) splitter.write(Buffer.from(l.trim(), 'hex'));
    splitter.end();
  });
}

function table(ids) {
  return ids.map((id) => {
    const c = REGISTRY[id];
    if (!c) return { id, known: false };
    let base = 0;
    for (const f of c.FIELDS)
      if (!f.extension) base = Math.max(base, f.offset + SIZES[f.type.replace('[]', '')] * (f.length || 1));
    return { id, known: true, name: c.MSG_NAME, crc_extra: c.MAGIC_NUMBER, min_length: base, max_length: c.PAYLOAD_LENGTH };
  });
}

const [cmd, arg, ...rest] = process.argv.slice(2);
const KEY = MavLinkPacketSignature.key(arg || '');
if (cmd === 'encode') {
  process.stdout.write(JSON.stringify(cases()) + '\n');
} else if (cmd === 'decode') {
  const chunks = [];
  process.stdin.on('data', (d) => chunks.push(d));
  process.stdin.on('end', async () => {
    process.stdout.write(JSON.stringify(await decode(Buffer.concat(chunks).toString().split('\n'))) + '\n');
  });
} else if (cmd === 'table') {
  process.stdout.write(JSON.stringify(table([arg, ...rest].map(Number))) + '\n');
} else {
  process.stderr.write('usage: peer.js encode|decode PASSPHRASE | table ID...\n');
  process.exit(2);
}
