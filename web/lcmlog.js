// hil scope: reading a run.lcm in the browser, streamed, so that a run of any length
// opens in bounded memory, from the server (fetch) or from a local file.
//
// The LCM event log format (lcm/eventlog.c): per event, big-endian, the sync word
// 0xEDA1DA01, int64 event number, int64 timestamp, int32 channel length, int32 data
// length, the channel, the data. The data of an LCM message is its int64 fingerprint
// followed by the fields in the order of msg/*.lcm, big-endian; booleans are one byte.
// The fingerprints come from the server (/api/info, computed by lcm-gen's C code), so a
// log of another layout is refused instead of misread.
'use strict';

(function () {
  const SYNC = 0xEDA1DA01;
  const TEXT = new TextDecoder();

  function str(dv, off, n) {
    const u8 = new Uint8Array(dv.buffer, dv.byteOffset + off, n);
    let end = u8.indexOf(0);
    if (end < 0) end = n;
    return TEXT.decode(u8.subarray(0, end));
  }

  // Field readers, offsets after the 8-byte fingerprint.
  const DECODE = {
    state: (d, o) => ({tick: Number(d.getBigInt64(o)), x_table_m: d.getFloat64(o + 8), x_motor_m: d.getFloat64(o + 16),
      v_mps: d.getFloat64(o + 24), a_mps2: d.getFloat64(o + 32), f_drive_n: d.getFloat64(o + 40),
      f_friction_n: d.getFloat64(o + 48), defl_m: d.getFloat64(o + 56), flags: d.getInt32(o + 80)}),
    ctrl: (d, o) => ({tick: Number(d.getBigInt64(o)), x_ref_m: d.getFloat64(o + 8), v_ref_mps: d.getFloat64(o + 16),
      a_ref_mps2: d.getFloat64(o + 24), pos_fb_m: d.getFloat64(o + 32), vel_fb_mps: d.getFloat64(o + 40),
      fe_m: d.getFloat64(o + 48), u_v: d.getFloat64(o + 56), enabled: d.getInt8(o + 64) !== 0,
      killed: d.getInt8(o + 65) !== 0}),
    event: (d, o) => ({tick: Number(d.getBigInt64(o)), code: d.getInt32(o + 8), on: d.getInt8(o + 12) !== 0,
      value: d.getFloat64(o + 13), source: str(d, o + 21, 16), text: str(d, o + 37, 96)}),
    bench: (d, o) => ({tick: Number(d.getBigInt64(o)), frame_hz: d.getInt32(o + 8), plant_hz: d.getInt32(o + 12),
      mode: d.getInt8(o + 16), seed: Number(d.getBigInt64(o + 17)), end_tick: Number(d.getBigInt64(o + 25)),
      instance: str(d, o + 33, 32)}),
  };
  const SIZE = {state: 8 + 84, ctrl: 8 + 66, event: 8 + 133, bench: 8 + 73};

  // Reads a stream (ReadableStream of Uint8Array chunks) of an LCM log and calls
  // on(channel, msg) for the channels it knows; others are counted. fingerprints:
  // {channel: "hex"} or null. Resolves to {events, skipped, bytes}.
  async function read(stream, fingerprints, on, progress) {
    const reader = stream.getReader();
    let buf = new Uint8Array(0), events = 0, skipped = 0, bytes = 0;
    const want = {};
    if (fingerprints)
      for (const k of Object.keys(DECODE)) if (fingerprints[k]) want[k] = BigInt('0x' + fingerprints[k]);
    for (;;) {
      const {value, done} = await reader.read();
      if (value) {
        bytes += value.length;
        const nb = new Uint8Array(buf.length + value.length);
        nb.set(buf); nb.set(value, buf.length); buf = nb;
      }
      let off = 0;
      const dv = new DataView(buf.buffer, buf.byteOffset, buf.byteLength);
      while (buf.length - off >= 28) {
        if (dv.getUint32(off) !== SYNC) throw new Error(`not an LCM log (no sync word at byte ${bytes - buf.length + off})`);
        const clen = dv.getInt32(off + 20), dlen = dv.getInt32(off + 24);
        if (clen < 0 || dlen < 0 || clen > 4096) throw new Error('a corrupt LCM event header');
        if (buf.length - off < 28 + clen + dlen) break;
        const ch = TEXT.decode(buf.subarray(off + 28, off + 28 + clen));
        const doff = off + 28 + clen;
        events++;
        const dec = DECODE[ch];
        if (dec && dlen === SIZE[ch]) {
          if (want[ch] !== undefined && BigInt.asUintN(64, dv.getBigInt64(doff)) !== want[ch])
            throw new Error(`channel ${ch}: another message layout than this build's (fingerprint)`);
          on(ch, dec(dv, doff + 8));
        } else {
          skipped++;
        }
        off = doff + dlen;
      }
      buf = buf.slice(off);
      if (progress) progress(bytes);
      if (done) break;
    }
    return {events, skipped, bytes};
  }

  window.HILLCM = {read, SIZE};
})();
