// Talking to the VMAST API: JSON calls, uploads with progress, the optional bearer token.
//
// Everything goes to same-origin /api/... paths; the page never contacts another host.

const TOKEN_KEY = "vmast.apiToken";

export function getToken() {
  try { return sessionStorage.getItem(TOKEN_KEY) || ""; } catch (e) { return ""; }
}

export function setToken(token) {
  try {
    if (token) sessionStorage.setItem(TOKEN_KEY, token);
    else sessionStorage.removeItem(TOKEN_KEY);
  } catch (e) { /* storage disabled: token lives for this page only */ }
  memoryToken = token || "";
}

let memoryToken = "";
const tokenListeners = [];

/** Called with no arguments when the API answers 401: the page asks for a token. */
export function onTokenNeeded(fn) { tokenListeners.push(fn); }

// Sent on every call: a custom header that a cross-site form cannot send (the server
// refuses cross-site changes; see backend/security.py).
const CLIENT_HEADER = { "X-VMAST-Client": "dashboard" };

/** The headers every API call carries (the client header, and the token when one is set). */
export function apiHeaders() { return authHeaders(); }

function authHeaders() {
  const t = getToken() || memoryToken;
  return t ? { ...CLIENT_HEADER, Authorization: `Bearer ${t}` } : { ...CLIENT_HEADER };
}

/** An API error with the server's message in words. */
export class ApiError extends Error {
  constructor(status, message, body) {
    super(message);
    this.name = "ApiError";
    this.status = status;
    this.body = body;
  }
}

/** Turn a FastAPI error body ({detail: str | [{loc, msg}]}) into one readable sentence. */
export function errorText(body, status) {
  if (body == null) return `HTTP ${status}`;
  if (typeof body === "string") return body || `HTTP ${status}`;
  const d = body.detail ?? body.error ?? body.message;
  if (typeof d === "string") return d;
  if (Array.isArray(d)) {
    return d.map((e) => {
      if (typeof e === "string") return e;
      const loc = Array.isArray(e.loc) ? e.loc.filter((p) => p !== "body").join(".") : "";
      return loc ? `${loc}: ${e.msg}` : (e.msg || JSON.stringify(e));
    }).join("; ");
  }
  if (d && typeof d === "object") return d.message || JSON.stringify(d);
  return `HTTP ${status}`;
}

async function parseBody(resp) {
  const type = resp.headers.get("content-type") || "";
  if (type.includes("application/json")) {
    try { return await resp.json(); } catch (e) { return null; }
  }
  return await resp.text();
}

/**
 * The ApiError of a failed answer (`resp.ok` false), with the server's words; a 401 first
 * tells the page to ask for a token. For every fetch() of the API, JSON or not.
 */
export async function apiError(resp) {
  const data = await parseBody(resp);
  if (resp.status === 401) tokenListeners.forEach((fn) => fn());
  return new ApiError(resp.status, errorText(data, resp.status), data);
}

/** fetch() an API path and return parsed JSON; throws ApiError with the server's words. */
export async function api(path, { method = "GET", json, body, headers = {}, signal } = {}) {
  const h = { Accept: "application/json", ...authHeaders(), ...headers };
  let payload = body;
  if (json !== undefined) {
    h["Content-Type"] = "application/json";
    payload = JSON.stringify(json);
  }
  const resp = await fetch(path, { method, headers: h, body: payload, signal });
  if (!resp.ok) throw await apiError(resp);
  return await parseBody(resp);
}

/**
 * POST a multipart form with upload progress (XMLHttpRequest: fetch has no upload events).
 * onProgress(fraction, loadedBytes, totalBytes).
 */
export function uploadForm(path, formData, onProgress) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", path);
    xhr.setRequestHeader("Accept", "application/json");
    const auth = authHeaders();
    for (const [k, v] of Object.entries(auth)) xhr.setRequestHeader(k, v);
    xhr.upload.onprogress = (ev) => {
      if (ev.lengthComputable && onProgress) onProgress(ev.loaded / ev.total, ev.loaded, ev.total);
    };
    xhr.onload = () => {
      let data = xhr.responseText;
      try { data = JSON.parse(xhr.responseText); } catch (e) { /* text */ }
      if (xhr.status >= 200 && xhr.status < 300) {
        if (onProgress) onProgress(1, 1, 1);
        resolve(data);
      } else {
        if (xhr.status === 401) tokenListeners.forEach((fn) => fn());
        reject(new ApiError(xhr.status, errorText(data, xhr.status), data));
      }
    };
    xhr.onerror = () => reject(new ApiError(0, "the upload failed: the server could not be reached", null));
    xhr.send(formData);
  });
}

/** A URL for a browser download, carrying the token as a query parameter is not allowed:
 *  downloads with a token are fetched as blobs instead (see download()). */
export async function download(path, fallbackName) {
  const resp = await fetch(path, { headers: authHeaders() });
  if (!resp.ok) {
    const data = await parseBody(resp);
    throw new ApiError(resp.status, errorText(data, resp.status), data);
  }
  const blob = await resp.blob();
  let name = fallbackName;
  const cd = resp.headers.get("content-disposition") || "";
  const m = /filename\*?=(?:UTF-8'')?"?([^";]+)"?/i.exec(cd);
  if (m) name = decodeURIComponent(m[1]);
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url;
  a.download = name;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
  return name;
}

/** Lists come back either as arrays or wrapped ({items: [...]} / {events: [...]}). */
export function asList(data, ...keys) {
  if (Array.isArray(data)) return data;
  if (data && typeof data === "object") {
    for (const k of [...keys, "items", "results", "data"]) {
      if (Array.isArray(data[k])) return data[k];
    }
  }
  return [];
}
