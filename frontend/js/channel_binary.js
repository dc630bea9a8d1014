// Channel reads as binary float64 arrays (`?format=binary`, backend/api/channel_binary.py):
// the same numbers as the JSON answer, bit for bit, without formatting and parsing a few
// hundred kB of decimal text on each side. Used by plots.js for the plots' group reads.
//
//   "VMCB" | uint32 LE header length H | H bytes UTF-8 JSON header | float64 LE arrays
//
// The header is the JSON answer with each channel's `t` and `y` replaced by `points`; the
// arrays follow in channel order, `t` then `y` of each, 8-byte aligned.

import { apiError, apiHeaders } from "./api.js";

export const BINARY_MEDIA_TYPE = "application/vnd.vmast.channels";
const MAGIC = [0x56, 0x4d, 0x43, 0x42];   // "VMCB"

/**
 * Decode a binary channel answer into the JSON answer's shape: `{..., channels: [{..., t, y}]}`
 * with `t` and `y` plain arrays (non-finite samples as `null`, as JSON has them).
 */
export function decodeChannels(buffer) {
  const bytes = new Uint8Array(buffer);
  if (bytes.length < 8 || MAGIC.some((b, i) => bytes[i] !== b)) throw new Error("not a binary channel answer");
  const h = new DataView(buffer).getUint32(4, true);
  const head = JSON.parse(new TextDecoder().decode(bytes.subarray(8, 8 + h)));
  let off = 8 + h;
  const take = (k, nonfinite) => {
    const a = new Float64Array(buffer, off, k);
    off += 8 * k;
    return nonfinite ? Array.from(a, (v) => (Number.isFinite(v) ? v : null)) : Array.from(a);
  };
  for (const c of head.channels) {
    const k = c.points;
    const nonfinite = !!c.nonfinite;
    delete c.points;
    delete c.nonfinite;
    c.t = take(k, false);
    c.y = take(k, nonfinite);
  }
  if (off !== buffer.byteLength) throw new Error(`binary channel answer: ${buffer.byteLength - off} bytes after the arrays`);
  return head;
}

/** GET a group read (`path` without `format=`) as binary; throws ApiError with the server's words (api.js apiError). */
export async function fetchChannelsBinary(path) {
  const url = `${path}${path.includes("?") ? "&" : "?"}format=binary`;
  const resp = await fetch(url, { headers: { Accept: `${BINARY_MEDIA_TYPE}, application/json`, ...apiHeaders() } });
  if (!resp.ok) throw await apiError(resp);
  return decodeChannels(await resp.arrayBuffer());
}
