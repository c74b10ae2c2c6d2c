// HTTP and WebSocket access to the usvgnc server (same origin only).
//
// The session token comes from the page's own URL (`/?token=T`); it goes out as an
// `Authorization: Bearer T` header on every fetch and as `?token=T` on WebSocket URLs.

const params = new URLSearchParams(window.location.search);
export const token = params.get("token") || "";

/** An answer of the server that is not 2xx, with its one-line message. */
export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
  }
}

function authHeaders(extra = {}) {
  const headers = { ...extra };
  if (token) headers.Authorization = `Bearer ${token}`;
  return headers;
}

/** The one-line message of an error body (`{"detail": ...}`), whatever its shape. */
function detailText(body, fallback) {
  if (!body || body.detail === undefined) return fallback;
  const d = body.detail;
  if (typeof d === "string") return d;
  if (Array.isArray(d)) {
    return d.map((e) => (e && e.msg ? `${(e.loc || []).join(".")}: ${e.msg}` : JSON.stringify(e)))
      .join("; ");
  }
  return JSON.stringify(d);
}

/**
 * Send a request to the server and return its JSON answer (or the Response when `raw`).
 * Throws ApiError with the server's one-line message on a non-2xx answer.
 */
export async function request(method, url, { json, form, raw = false } = {}) {
  const init = { method, headers: authHeaders(), cache: "no-store" };
  if (json !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(json);
  } else if (form !== undefined) {
    init.body = form;
  }
  let resp;
  try {
    resp = await fetch(url, init);
  } catch (err) {
    throw new ApiError(0, `no answer from the server for ${url} (${err.message})`);
  }
  if (!resp.ok) {
    let text = `${resp.status} ${resp.statusText}`;
    try {
      text = detailText(await resp.json(), text);
    } catch {
      // not JSON: keep the status line
    }
    if (resp.status === 401) text = `${text} (open the page with the URL that usvgnc serve printed, ?token=…)`;
    throw new ApiError(resp.status, text);
  }
  return raw ? resp : resp.json();
}

/** Hand a blob to the browser as a downloaded file. */
export function saveBlob(blob, filename) {
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url;
  a.download = filename;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

function filenameOf(resp, fallback) {
  const cd = resp.headers.get("Content-Disposition") || "";
  const m = /filename\*?=(?:UTF-8'')?"?([^";]+)"?/i.exec(cd);
  return m ? decodeURIComponent(m[1]) : fallback;
}

/** Fetch a file with the token header and save it (downloads need the header too). */
export async function download(method, url, fallbackName, json) {
  const resp = await request(method, url, { json, raw: true });
  saveBlob(await resp.blob(), filenameOf(resp, fallbackName));
}

/** The absolute WebSocket URL of a server route (this origin), with the token. */
export function wsUrl(path) {
  const proto = window.location.protocol === "https:" ? "wss:" : "ws:";
  return `${proto}//${window.location.host}${path}?token=${encodeURIComponent(token)}`;
}
