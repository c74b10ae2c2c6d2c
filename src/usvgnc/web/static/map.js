// The map: a canvas in local NED metres, north up (screen up = +x north), east right
// (screen right = +y east). Grid with labelled metres, scale bar, north arrow; wheel zoom
// about the cursor, drag to pan. What is drawn on it comes from the `layers` callback;
// what a click or a drag means comes from the `delegate` (the path editor).

const CLICK_SLOP_PX = 4;
const MIN_SCALE = 1e-3; // px per metre
const MAX_SCALE = 200;

/** The "nice" number (1, 2 or 5 times a power of ten) at or above `raw`. */
export function niceStep(raw) {
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

function formatMetres(v, step) {
  const decimals = step >= 1 ? 0 : Math.min(6, Math.ceil(-Math.log10(step)));
  return v.toFixed(decimals);
}

export class MapView {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.centerN = 0; // metres, the point at the canvas centre
    this.centerE = 0;
    this.scale = 2; // px per metre
    this.width = 1;
    this.height = 1;
    this.layers = () => {};
    this.delegate = null;
    this.onView = () => {};
    this.onHover = () => {};
    this.drawCount = 0;
    this._gesture = null;
    this._pending = false;
    this._resize();
    new ResizeObserver(() => this._resize()).observe(canvas.parentElement);
    this._listen();
  }

  // ------------------------------------------------------------------ transforms
  /** Screen CSS pixels of the local point (north, east). */
  toScreen(n, e) {
    return [this.width / 2 + (e - this.centerE) * this.scale,
      this.height / 2 - (n - this.centerN) * this.scale];
  }

  /** Local [north, east] metres of the screen point (CSS pixels from the canvas corner). */
  toWorld(sx, sy) {
    return [this.centerN - (sy - this.height / 2) / this.scale,
      this.centerE + (sx - this.width / 2) / this.scale];
  }

  zoomAt(sx, sy, factor) {
    const [n, e] = this.toWorld(sx, sy);
    this.scale = Math.min(MAX_SCALE, Math.max(MIN_SCALE, this.scale * factor));
    // keep the world point under the cursor where it was
    this.centerN = n + (sy - this.height / 2) / this.scale;
    this.centerE = e - (sx - this.width / 2) / this.scale;
    this.changed();
  }

  panBy(dsx, dsy) {
    this.centerE -= dsx / this.scale;
    this.centerN += dsy / this.scale;
    this.changed();
  }

  /** Fit the view to bounds {nMin, nMax, eMin, eMax} (metres) with a margin. */
  fit(b, marginPx = 40) {
    if (!b || !isFinite(b.nMin)) return;
    const spanN = Math.max(b.nMax - b.nMin, 10);
    const spanE = Math.max(b.eMax - b.eMin, 10);
    const sx = (this.width - 2 * marginPx) / spanE;
    const sy = (this.height - 2 * marginPx) / spanN;
    this.scale = Math.min(MAX_SCALE, Math.max(MIN_SCALE, Math.min(sx, sy)));
    this.centerN = (b.nMin + b.nMax) / 2;
    this.centerE = (b.eMin + b.eMax) / 2;
    this.changed();
  }

  /** Keep (n, e) on screen, recentring when it comes near an edge. */
  keepInView(n, e, marginPx = 60) {
    const [sx, sy] = this.toScreen(n, e);
    if (sx < marginPx || sy < marginPx || sx > this.width - marginPx ||
        sy > this.height - marginPx) {
      this.centerN = n;
      this.centerE = e;
      this.changed();
    }
  }

  changed() {
    this.onView();
    this.requestDraw();
  }

  // ------------------------------------------------------------------ drawing
  requestDraw() {
    if (this._pending) return;
    this._pending = true;
    requestAnimationFrame(() => {
      this._pending = false;
      this.draw();
    });
  }

  _resize() {
    const rect = this.canvas.parentElement.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    this.width = Math.max(1, Math.floor(rect.width));
    this.height = Math.max(1, Math.floor(rect.height));
    this.canvas.style.width = `${this.width}px`;
    this.canvas.style.height = `${this.height}px`;
    this.canvas.width = Math.round(this.width * dpr);
    this.canvas.height = Math.round(this.height * dpr);
    this.ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    this.requestDraw();
  }

  draw() {
    const ctx = this.ctx;
    ctx.save();
    ctx.fillStyle = "#f7f9fb";
    ctx.fillRect(0, 0, this.width, this.height);
    this._grid(ctx);
    this.layers(ctx, this);
    this._scaleBar(ctx);
    this._northArrow(ctx);
    ctx.restore();
    this.drawCount += 1;
  }

  _grid(ctx) {
    const step = niceStep(90 / this.scale);
    const [nTop, eLeft] = this.toWorld(0, 0);
    const [nBottom, eRight] = this.toWorld(this.width, this.height);
    ctx.lineWidth = 1;
    ctx.font = "11px system-ui, sans-serif";
    ctx.fillStyle = "#57606a";
    // east lines (vertical)
    for (let e = Math.ceil(eLeft / step) * step; e <= eRight; e += step) {
      const [sx] = this.toScreen(0, e);
      const x = Math.round(sx) + 0.5;
      ctx.strokeStyle = Math.abs(e) < step / 2 ? "#9aa5b1" : "#dde3ea";
      ctx.beginPath();
      ctx.moveTo(x, 0);
      ctx.lineTo(x, this.height);
      ctx.stroke();
      ctx.textAlign = "center";
      ctx.textBaseline = "bottom";
      ctx.fillText(`${formatMetres(e, step)}`, x, this.height - 3);
    }
    // north lines (horizontal)
    for (let n = Math.ceil(nBottom / step) * step; n <= nTop; n += step) {
      const [, sy] = this.toScreen(n, 0);
      const y = Math.round(sy) + 0.5;
      ctx.strokeStyle = Math.abs(n) < step / 2 ? "#9aa5b1" : "#dde3ea";
      ctx.beginPath();
      ctx.moveTo(0, y);
      ctx.lineTo(this.width, y);
      ctx.stroke();
      ctx.textAlign = "left";
      ctx.textBaseline = "middle";
      ctx.fillText(`${formatMetres(n, step)}`, 3, y - 7);
    }
    this.gridStep = step;
  }

  _scaleBar(ctx) {
    const lengthM = niceStep(120 / this.scale);
    const px = lengthM * this.scale;
    const x0 = 16;
    const y0 = this.height - 34;
    ctx.fillStyle = "rgba(255,255,255,0.85)";
    ctx.font = "12px system-ui, sans-serif";
    const textW = ctx.measureText(`${lengthM} m · grid ${this.gridStep} m`).width;
    ctx.fillRect(x0 - 6, y0 - 18, Math.max(px, textW) + 12, 26);
    ctx.strokeStyle = "#1f2328";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(x0, y0 - 5);
    ctx.lineTo(x0, y0);
    ctx.lineTo(x0 + px, y0);
    ctx.lineTo(x0 + px, y0 - 5);
    ctx.stroke();
    ctx.fillStyle = "#1f2328";
    ctx.font = "12px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    const m = (v) => (v >= 1000 ? `${v / 1000} km` : `${v} m`);
    const label = `${m(lengthM)} · grid ${m(this.gridStep)}`;
    ctx.textAlign = "left";
    ctx.fillText(label, x0, y0 - 4);
  }

  _northArrow(ctx) {
    const x = this.width - 24;
    const y = 30;
    ctx.fillStyle = "#1f2328";
    ctx.beginPath();
    ctx.moveTo(x, y - 14);
    ctx.lineTo(x + 7, y + 6);
    ctx.lineTo(x, y + 2);
    ctx.lineTo(x - 7, y + 6);
    ctx.closePath();
    ctx.fill();
    ctx.font = "bold 12px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    ctx.fillText("N", x, y + 8);
  }

  // ------------------------------------------------------------------ input
  _local(ev) {
    const rect = this.canvas.getBoundingClientRect();
    return [ev.clientX - rect.left, ev.clientY - rect.top];
  }

  _listen() {
    const c = this.canvas;
    c.addEventListener("contextmenu", (ev) => ev.preventDefault());
    c.addEventListener("mousedown", (ev) => {
      if (ev.button === 1) ev.preventDefault(); // no autoscroll: the middle button pans
    });
    c.addEventListener("wheel", (ev) => {
      ev.preventDefault();
      const [sx, sy] = this._local(ev);
      const unit = ev.deltaMode === 1 ? 16 : ev.deltaMode === 2 ? 400 : 1;
      this.zoomAt(sx, sy, Math.exp(-ev.deltaY * unit * 0.0015));
    }, { passive: false });
    c.addEventListener("pointerdown", (ev) => {
      const [sx, sy] = this._local(ev);
      c.focus({ preventScroll: true });
      let drag = null;
      if (ev.button === 0 && this.delegate) drag = this.delegate.dragStart(sx, sy, ev);
      this._gesture = { id: ev.pointerId, button: ev.button, x0: sx, y0: sy, last: [sx, sy],
        moved: false, drag, shift: ev.shiftKey, ctrl: ev.ctrlKey || ev.metaKey };
      c.setPointerCapture(ev.pointerId);
    });
    c.addEventListener("pointermove", (ev) => {
      const [sx, sy] = this._local(ev);
      this.onHover(this.toWorld(sx, sy), [sx, sy]);
      const g = this._gesture;
      if (!g || g.id !== ev.pointerId) {
        if (this.delegate) this.delegate.hover(sx, sy);
        return;
      }
      if (!g.moved && Math.hypot(sx - g.x0, sy - g.y0) > CLICK_SLOP_PX) g.moved = true;
      if (!g.moved) return;
      if (g.drag) {
        g.drag.move(this.toWorld(sx, sy));
      } else if (this.delegate ? this.delegate.canPan(g.button) : true) {
        this.panBy(sx - g.last[0], sy - g.last[1]);
      }
      g.last = [sx, sy];
    });
    const end = (ev, cancelled) => {
      const g = this._gesture;
      if (!g || g.id !== ev.pointerId) return;
      this._gesture = null;
      if (c.hasPointerCapture(ev.pointerId)) c.releasePointerCapture(ev.pointerId);
      if (g.drag) {
        g.drag.end(g.moved && !cancelled);
        return;
      }
      if (!g.moved && !cancelled && this.delegate) {
        const [sx, sy] = this._local(ev);
        this.delegate.click(sx, sy, { button: g.button, shift: g.shift, ctrl: g.ctrl });
      }
    };
    c.addEventListener("pointerup", (ev) => end(ev, false));
    c.addEventListener("pointercancel", (ev) => end(ev, true));
    c.addEventListener("pointerleave", () => this.onHover(null, null));
  }
}
