// HTTP calls of the viewer: every request carries `Authorization: Bearer <token>` when a token
// is set (kept in sessionStorage, so it is gone with the tab). URLs are relative to the page, so
// the viewer also works behind a path prefix.

const TOKEN_KEY = "fusionnav.token";

export function token() {
  return sessionStorage.getItem(TOKEN_KEY) || "";
}

export function setToken(value) {
  if (value) sessionStorage.setItem(TOKEN_KEY, value);
  else sessionStorage.removeItem(TOKEN_KEY);
}

function headers(extra = {}) {
  const t = token();
  return t ? { ...extra, Authorization: `Bearer ${t}` } : extra;
}

export class ApiError extends Error {
  constructor(status, problem) {
    super(problem.detail || problem.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

async function check(response) {
  if (response.ok) return response;
  let problem = {};
  try { problem = await response.json(); } catch { /* not a problem body */ }
  throw new ApiError(response.status, problem);
}

export async function getJson(url) {
  return (await check(await fetch(url, { headers: headers() }))).json();
}

export async function postJson(url, body) {
  const response = await fetch(url, {
    method: "POST", headers: headers({ "Content-Type": "application/json" }),
    body: JSON.stringify(body),
  });
  return (await check(response)).json();
}

export async function postForm(url, form) {
  return (await check(await fetch(url, { method: "POST", headers: headers(), body: form })))
    .json();
}

export async function getImage(url) {
  const blob = await (await check(await fetch(url, { headers: headers() }))).blob();
  return createImageBitmap(blob);
}

// Read the Server-Sent Events stream at `url` with fetch (EventSource cannot send headers),
// calling onFrame(object) per `frame` event and onState("ok" | "error: ...") on changes;
// reconnects after `retryMs`. Returns a function that stops it.
export function streamEvents(url, onFrame, onState, retryMs = 1000) {
  let stopped = false;
  let controller = null;
  async function once() {
    controller = new AbortController();
    const response = await check(await fetch(url, {
      headers: headers({ Accept: "text/event-stream" }), signal: controller.signal,
    }));
    onState("ok");
    const reader = response.body.getReader();
    const decoder = new TextDecoder();
    let buffer = "";
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      buffer += decoder.decode(value, { stream: true });
      let end;
      while ((end = buffer.indexOf("\n\n")) >= 0) {
        const block = buffer.slice(0, end);
        buffer = buffer.slice(end + 2);
        let event = "message";
        const data = [];
        for (const line of block.split("\n")) {
          if (line.startsWith("event:")) event = line.slice(6).trim();
          else if (line.startsWith("data:")) data.push(line.slice(5).replace(/^ /, ""));
        }
        if (event === "frame" && data.length) onFrame(JSON.parse(data.join("\n")));
      }
    }
  }
  (async () => {
    while (!stopped) {
      try {
        await once();
        if (!stopped) onState("error: stream ended");
      } catch (err) {
        if (stopped) break;
        onState(`error: ${err.message}`);
        if (err.status === 401 || err.status === 403) break; // until the token changes
      }
      await new Promise((resolve) => setTimeout(resolve, retryMs));
    }
  })();
  return () => { stopped = true; if (controller) controller.abort(); };
}
