// Live supervision of a `usvgnc run` session: the server relays the runtime's topics
// (runtime/topics.py) over WS /ws/live; GET /api/live gives the latest of each topic on
// (re)connect, so the path sent once at the start is known to a page opened later.

import { request, wsUrl } from "./api.js";

const KEEP = 6000; // samples kept per live series (10 min at 10 Hz)
const TRAIL = 3000;
const EVENTS = 200;
export const STALE_S = 2.0; // no navigation for this long (page clock): shown as stale
const GUIDANCE_MODES = { 0: "follow", 1: "circle", 2: "stop" };

function series() {
  return { t: [], v: [] };
}

function push(s, t, v) {
  s.t.push(t);
  s.v.push(v);
  if (s.t.length > KEEP) {
    s.t.splice(0, s.t.length - KEEP);
    s.v.splice(0, s.v.length - KEEP);
  }
}

export class LiveState {
  constructor() {
    this.wsOpen = false;
    this.runtime = false; // a runtime is publishing to the server
    this.latest = {}; // topic -> data
    this.receivedAt = {}; // topic -> performance.now() ms
    this.trail = []; // [[n, e]]
    this.events = []; // newest last
    this.messages = 0;
    this.s = {
      y1: series(), u: series(), uRef: series(), psi: series(), r: series(), rRef: series(),
      delta: series(),
    };
    this.onUpdate = () => {};
    this._ws = null;
    this._retryMs = 500;
    this._closed = false;
  }

  start() {
    this._closed = false;
    this._connect();
  }

  stop() {
    this._closed = true;
    if (this._ws) this._ws.close();
  }

  async refresh() {
    try {
      const snap = await request("GET", "/api/live");
      this.runtime = Boolean(snap.connected);
      for (const [topic, data] of Object.entries(snap.latest || {})) {
        if (!(topic in this.latest)) this.handle({ topic, data }, false);
      }
      this.onUpdate();
    } catch {
      // the WebSocket's own state says what is wrong; nothing to add here
    }
  }

  _connect() {
    let ws;
    try {
      ws = new WebSocket(wsUrl("/ws/live"));
    } catch {
      this._retry();
      return;
    }
    this._ws = ws;
    ws.addEventListener("open", () => {
      this.wsOpen = true;
      this._retryMs = 500;
      this.refresh();
      this.onUpdate();
    });
    ws.addEventListener("message", (ev) => {
      let msg;
      try {
        msg = JSON.parse(ev.data);
      } catch {
        return; // not ours
      }
      this.handle(msg, true);
      this.onUpdate();
    });
    ws.addEventListener("close", () => {
      this.wsOpen = false;
      this._ws = null;
      this.onUpdate();
      this._retry();
    });
  }

  _retry() {
    if (this._closed) return;
    setTimeout(() => this._connect(), this._retryMs);
    this._retryMs = Math.min(this._retryMs * 2, 10000);
  }

  /** Take one relayed message `{topic, data}`. */
  handle(msg, fresh) {
    if (!msg || typeof msg.topic !== "string" || typeof msg.data !== "object" || !msg.data) return;
    const { topic, data } = msg;
    this.messages += 1;
    if (topic === "/status") {
      this.runtime = Boolean(data.connected);
      if (!this.runtime) this.receivedAt["/navigation"] = undefined;
      this.events.push({ t: null, kind: "link", detail: this.runtime
        ? "runtime connected to the server" : "runtime disconnected from the server" });
      return;
    }
    if (topic === "/meta" && this.latest["/meta"] && data.start_unix_s !== this.latest["/meta"].start_unix_s) {
      this.clearRun();
    }
    this.latest[topic] = data;
    this.receivedAt[topic] = fresh ? performance.now() : undefined;
    const t = Number(data.t);
    switch (topic) {
      case "/navigation":
        this.trail.push([data.x, data.y]);
        if (this.trail.length > TRAIL) this.trail.splice(0, this.trail.length - TRAIL);
        push(this.s.u, t, data.u);
        push(this.s.psi, t, (data.psi * 180) / Math.PI);
        push(this.s.r, t, (data.r * 180) / Math.PI);
        break;
      case "/guidance":
        push(this.s.y1, t, data.y1);
        push(this.s.uRef, t, data.u_ref);
        push(this.s.rRef, t, (data.r_ref * 180) / Math.PI);
        break;
      case "/vehicle":
        push(this.s.delta, t, data.delta);
        break;
      case "/event":
        this.events.push({ t, kind: data.kind, detail: data.detail });
        if (this.events.length > EVENTS) this.events.splice(0, this.events.length - EVENTS);
        break;
      default:
        break;
    }
  }

  clearRun() {
    this.trail = [];
    for (const k of Object.keys(this.s)) this.s[k] = series();
  }

  /** Seconds since the last navigation message arrived (Infinity: none). */
  navAgeS() {
    const at = this.receivedAt["/navigation"];
    return at === undefined ? Infinity : (performance.now() - at) / 1000;
  }

  lastEvent(kind) {
    for (let i = this.events.length - 1; i >= 0; i--) if (this.events[i].kind === kind) return this.events[i];
    return null;
  }

  guidanceMode() {
    const g = this.latest["/guidance"];
    return g ? GUIDANCE_MODES[g.mode] ?? String(g.mode) : null;
  }

  tNow() {
    let t = -Infinity;
    for (const topic of ["/navigation", "/guidance", "/timing"]) {
      const d = this.latest[topic];
      if (d && isFinite(d.t)) t = Math.max(t, d.t);
    }
    return isFinite(t) ? t : 0;
  }
}
