// The REST API as promises. Every failure becomes an ApiError whose message is the
// server's sentence ("duration_s = -1 is not allowed: ..."), never raw JSON.

export class ApiError extends Error {
  /** @param {number} status @param {string} code @param {string} message */
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
  }
}

const TOKEN_KEY = "vgc-token";

/** The token for servers started with --token (kept in this browser only). */
export function token() {
  return localStorage.getItem(TOKEN_KEY) || "";
}

export function setToken(value) {
  if (value) localStorage.setItem(TOKEN_KEY, value);
  else localStorage.removeItem(TOKEN_KEY);
}

/**
 * Call the API. `body` is sent as JSON unless it is a string (sent as text/csv).
 * Resolves to the parsed JSON (or null for 204). With `timeoutMs`, a request with no
 * answer by then is abandoned and fails with code "timeout".
 */
export async function api(method, path, body, { timeoutMs } = {}) {
  const headers = {};
  if (token()) headers["Authorization"] = `Bearer ${token()}`;
  let payload;
  if (typeof body === "string") {
    headers["Content-Type"] = "text/csv";
    payload = body;
  } else if (body !== undefined) {
    headers["Content-Type"] = "application/json";
    payload = JSON.stringify(body);
  }
  let response;
  const signal = timeoutMs ? AbortSignal.timeout(timeoutMs) : undefined;
  try {
    response = await fetch(path, { method, headers, body: payload, signal });
  } catch (err) {
    if (signal?.aborted) {
      throw new ApiError(0, "timeout", `No answer from the server within ${timeoutMs} ms.`);
    }
    throw new ApiError(0, "network", "The server cannot be reached: is vgc serve running?");
  }
  if (response.status === 204) return null;
  let text;
  try {
    text = await response.text();
  } catch (err) {
    // The timeout can also fire while the body is still arriving (a loaded machine).
    if (signal?.aborted) {
      throw new ApiError(0, "timeout", `No complete answer from the server within ${timeoutMs} ms.`);
    }
    throw new ApiError(0, "network", "The connection broke before the answer was complete.");
  }
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = null;
  }
  if (!response.ok) {
    const message = data && data.message ? sentence(data.message) : `The server answered ${response.status}.`;
    throw new ApiError(response.status, data && data.error ? data.error : "http", message);
  }
  return data;
}

/** A server message as a sentence: capital first letter, final full stop. */
export function sentence(text) {
  const s = String(text).trim();
  if (!s) return s;
  const first = s[0].toUpperCase() + s.slice(1);
  return /[.!?]$/.test(first) ? first : first + ".";
}
