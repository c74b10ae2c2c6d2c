// The path being drawn (a `[path]` table of the scenario file) and the map tools that
// edit it: draw (append, drag to move, shift+click a leg to insert, right-click to
// delete), insert, delete, pan. Every edit can be undone.

export const WAYPOINT_KINDS = ["polyline", "spline", "points", "line"];
const HIT_PX = 9;
const LEG_PX = 12;
const UNDO_DEPTH = 200;

function round(v) {
  return Math.round(v * 100) / 100; // cm: what a click can mean
}

export class PathModel {
  constructor() {
    this.kind = "polyline";
    this.points = []; // [[north_m, east_m], ...]
    this.turnRadius = 10;
    this.arc = { center: [0, 0], radius: 50, start_deg: 0, sweep_deg: 180 };
    this.bell = { variant: "paper", origin: [0, 0], heading_deg: 0 };
    this.onChange = () => {};
    this._undo = [];
    this.version = 0;
  }

  usesWaypoints() {
    return WAYPOINT_KINDS.includes(this.kind);
  }

  _snapshot() {
    return JSON.stringify({ kind: this.kind, points: this.points, turnRadius: this.turnRadius,
      arc: this.arc, bell: this.bell });
  }

  _restore(text) {
    const s = JSON.parse(text);
    Object.assign(this, s);
  }

  /** Remember the present path so that undo() comes back to it; call before an edit. */
  remember() {
    this._undo.push(this._snapshot());
    if (this._undo.length > UNDO_DEPTH) this._undo.shift();
  }

  canUndo() {
    return this._undo.length > 0;
  }

  undo() {
    if (!this._undo.length) return false;
    this._restore(this._undo.pop());
    this.changed("undo");
    return true;
  }

  changed(why) {
    this.version += 1;
    this.onChange(why);
  }

  append(n, e) {
    this.remember();
    if (this.kind === "line" && this.points.length >= 2) {
      this.points[this.points.length - 1] = [round(n), round(e)];
    } else {
      this.points.push([round(n), round(e)]);
    }
    this.changed("append");
  }

  insert(index, n, e) {
    this.remember();
    this.points.splice(index, 0, [round(n), round(e)]);
    this.changed("insert");
  }

  remove(index) {
    if (index < 0 || index >= this.points.length) return;
    this.remember();
    this.points.splice(index, 1);
    this.changed("remove");
  }

  clear() {
    if (!this.points.length) return;
    this.remember();
    this.points = [];
    this.changed("clear");
  }

  /** Replace the whole path by a `[path]` table (an imported file, a live path). */
  setTable(table) {
    this.remember();
    const kind = table.kind;
    if (WAYPOINT_KINDS.includes(kind)) {
      this.kind = kind;
      this.points = table.points.map(([n, e]) => [Number(n), Number(e)]);
      if (table.turn_radius !== undefined) this.turnRadius = Number(table.turn_radius);
    } else if (kind === "arc") {
      this.kind = kind;
      this.arc = { center: table.center, radius: table.radius, start_deg: table.start_deg ?? 0,
        sweep_deg: table.sweep_deg };
    } else if (kind === "bell") {
      this.kind = kind;
      this.bell = { variant: table.variant ?? "paper", origin: table.origin ?? [0, 0],
        heading_deg: table.heading_deg ?? 0 };
    } else {
      throw new Error(`path kind ${kind} cannot be edited here`);
    }
    this.changed("set");
  }

  /** The `[path]` table, or null with `this.why` saying what is missing. */
  table() {
    this.why = "";
    switch (this.kind) {
      case "polyline":
      case "spline":
      case "points":
        if (this.points.length < 2) {
          this.why = "click the map to add at least two waypoints";
          return null;
        }
        return this.kind === "polyline"
          ? { kind: "polyline", points: this.points, turn_radius: this.turnRadius }
          : { kind: this.kind, points: this.points };
      case "line":
        if (this.points.length < 2) {
          this.why = "click the map to place the two ends of the line";
          return null;
        }
        return { kind: "line", points: [this.points[0], this.points[this.points.length - 1]] };
      case "arc":
        return { kind: "arc", center: this.arc.center, radius: this.arc.radius,
          start_deg: this.arc.start_deg, sweep_deg: this.arc.sweep_deg };
      case "bell":
        return { kind: "bell", variant: this.bell.variant, origin: this.bell.origin,
          heading_deg: this.bell.heading_deg };
      default:
        this.why = `unknown kind ${this.kind}`;
        return null;
    }
  }

  /** Draggable handles: waypoints, or the arc's centre / the bell's origin. */
  handles() {
    if (this.usesWaypoints()) return this.points.map((p, i) => ({ type: "wp", i, n: p[0], e: p[1] }));
    if (this.kind === "arc") return [{ type: "center", n: this.arc.center[0], e: this.arc.center[1] }];
    if (this.kind === "bell") return [{ type: "origin", n: this.bell.origin[0], e: this.bell.origin[1] }];
    return [];
  }

  moveHandle(h, n, e) {
    const p = [round(n), round(e)];
    if (h.type === "wp") this.points[h.i] = p;
    else if (h.type === "center") this.arc.center = p;
    else if (h.type === "origin") this.bell.origin = p;
  }
}

/** The map delegate: what clicks and drags on the map do to the path. */
export class PathEditor {
  constructor(model, view) {
    this.model = model;
    this.view = view;
    this.tool = "draw";
    this.selected = -1;
    this.enabled = true;
    this.onSelect = () => {};
  }

  setTool(tool) {
    this.tool = tool;
    this.view.canvas.dataset.tool = tool;
  }

  hit(sx, sy) {
    let best = null;
    let bestD = HIT_PX;
    for (const h of this.model.handles()) {
      const [hx, hy] = this.view.toScreen(h.n, h.e);
      const d = Math.hypot(hx - sx, hy - sy);
      if (d <= bestD) {
        best = h;
        bestD = d;
      }
    }
    return best;
  }

  /** The leg nearest the screen point: {index to insert at, distance px, world point}. */
  nearestLeg(sx, sy) {
    const pts = this.model.points;
    let best = null;
    for (let i = 0; i + 1 < pts.length; i++) {
      const [ax, ay] = this.view.toScreen(pts[i][0], pts[i][1]);
      const [bx, by] = this.view.toScreen(pts[i + 1][0], pts[i + 1][1]);
      const dx = bx - ax;
      const dy = by - ay;
      const len2 = dx * dx + dy * dy || 1;
      const u = Math.max(0, Math.min(1, ((sx - ax) * dx + (sy - ay) * dy) / len2));
      const px = ax + u * dx;
      const py = ay + u * dy;
      const d = Math.hypot(px - sx, py - sy);
      if (!best || d < best.dist) best = { index: i + 1, dist: d, world: this.view.toWorld(px, py) };
    }
    return best;
  }

  select(i) {
    this.selected = i;
    this.onSelect(i);
    this.view.requestDraw();
  }

  // -------------------------------------------------------------- MapView delegate
  canPan(button) {
    return button !== 0 || this.tool === "pan" || this.tool === "draw" || !this.enabled;
  }

  dragStart(sx, sy) {
    if (!this.enabled || this.tool === "pan" || this.tool === "delete") return null;
    const h = this.hit(sx, sy);
    if (!h) return null;
    if (h.type === "wp") this.select(h.i);
    let remembered = false;
    return {
      move: ([n, e]) => {
        if (!remembered) {
          this.model.remember();
          remembered = true;
        }
        this.model.moveHandle(h, n, e);
        this.model.changed("drag");
      },
      end: () => {},
    };
  }

  click(sx, sy, { button, shift }) {
    if (!this.enabled) return;
    const m = this.model;
    const h = this.hit(sx, sy);
    if (button === 2) {
      if (h && h.type === "wp" && this.tool !== "pan") {
        m.remove(h.i);
        this.select(-1);
      }
      return;
    }
    if (button !== 0 || this.tool === "pan") return;
    if (!m.usesWaypoints()) return; // arc and bell: drag their handle, edit their fields
    if (this.tool === "delete") {
      if (h && h.type === "wp") {
        m.remove(h.i);
        this.select(-1);
      }
      return;
    }
    if (h) {
      this.select(h.type === "wp" ? h.i : -1);
      return;
    }
    const [n, e] = this.view.toWorld(sx, sy);
    if (this.tool === "insert" || shift) {
      const leg = this.nearestLeg(sx, sy);
      const reach = this.tool === "insert" ? 4 * LEG_PX : LEG_PX;
      if (leg && leg.dist <= reach) {
        m.insert(leg.index, leg.world[0], leg.world[1]);
        this.select(leg.index);
        return;
      }
      if (this.tool === "insert" && m.points.length >= 2) return;
    }
    m.append(n, e);
    this.select(m.points.length - 1);
  }

  hover(sx, sy) {
    const h = this.enabled ? this.hit(sx, sy) : null;
    let cursor = { draw: "crosshair", insert: "copy", delete: "default", pan: "grab" }[this.tool];
    if (h && this.tool !== "pan") cursor = this.tool === "delete" ? "pointer" : "move";
    this.view.canvas.style.cursor = cursor;
  }
}
