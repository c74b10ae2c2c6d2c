// The scenario form, generated from the scenario's JSON schema (GET /api/scenario/schema):
// one collapsible fieldset per section, number inputs with the schema's ranges, units from
// the key suffix or the description, enums as selects. Fields are keyed by their dotted
// scenario key (`guidance.k1`), which is also how the server's 422 messages name them.

const UNIT_SUFFIXES = [
  ["_deg_s", "deg/s"], ["_m_s", "m/s"], ["_deg", "deg"], ["_hz", "Hz"], ["_m", "m"],
  ["_s", "s"],
];
const UNIT_WORD = /^(m|s|m\/s|rad|rad\/s|deg|deg\/s|1\/s|1\/m|1\/\(m s\)|m\^2\/s|Hz|%)$/;

/** The unit of a field, from its key suffix or its description ("1/s, gain"; "speed (m/s)";
 * "desired surge (m/s), up to 3": the first parenthesis that holds a unit). */
export function unitOf(key, description) {
  const d = (description || "").trim();
  if (UNIT_WORD.test(d)) return d;
  const lead = /^([^\s,]+),\s/.exec(d);
  if (lead && UNIT_WORD.test(lead[1])) return lead[1];
  for (const group of d.matchAll(/\(([^()]{1,14})\)/g)) {
    const inner = group[1];
    if (UNIT_WORD.test(inner) || /^[\w^/ ]+$/.test(inner) && /\//.test(inner)) return inner;
  }
  for (const [suffix, unit] of UNIT_SUFFIXES) if (key.endsWith(suffix)) return unit;
  return "";
}

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) if (c) e.append(c);
  return e;
}

function getPath(obj, key) {
  let o = obj;
  for (const part of key.split(".")) {
    if (o === null || o === undefined || typeof o !== "object") return undefined;
    o = o[part];
  }
  return o;
}

function setPath(obj, key, value) {
  const parts = key.split(".");
  let o = obj;
  for (const part of parts.slice(0, -1)) {
    if (typeof o[part] !== "object" || o[part] === null) o[part] = {};
    o = o[part];
  }
  o[parts[parts.length - 1]] = value;
}

/** The field's own validation message, or "" (the server stays the authority). */
function rangeProblem(v, s) {
  if (s.minimum !== undefined && v < s.minimum) return `must be ≥ ${s.minimum}`;
  if (s.maximum !== undefined && v > s.maximum) return `must be ≤ ${s.maximum}`;
  if (s.exclusiveMinimum !== undefined && v <= s.exclusiveMinimum) {
    return `must be > ${s.exclusiveMinimum}`;
  }
  if (s.exclusiveMaximum !== undefined && v >= s.exclusiveMaximum) {
    return `must be < ${s.exclusiveMaximum}`;
  }
  return "";
}

export class ScenarioForm {
  /**
   * @param {HTMLElement} root where the sections go
   * @param {object} schema the scenario JSON schema
   * @param {object} initial a complete scenario dict (GET /api/scenario/default) or {}
   * @param {object} opts onChange(key), hoist {dottedKey: element} to place a field elsewhere
   */
  constructor(root, schema, initial, { onChange = () => {}, hoist = {}, skip = ["path"] } = {}) {
    this.root = root;
    this.schema = schema;
    this.defs = schema.$defs || schema.definitions || {};
    this.initial = initial || {};
    this.onChange = onChange;
    this.hoist = hoist;
    this.skip = new Set(skip);
    this.fields = new Map();
    this.sections = new Map(); // dotted key -> <details>
    this.build();
  }

  resolve(s) {
    let node = s || {};
    for (let i = 0; i < 8; i++) {
      if (node.$ref) {
        const name = node.$ref.split("/").pop();
        node = { ...this.defs[name], ...Object.fromEntries(
          Object.entries(node).filter(([k]) => k !== "$ref")) };
      } else if (node.allOf && node.allOf.length === 1) {
        const { allOf, ...rest } = node;
        node = { ...allOf[0], ...rest };
      } else {
        break;
      }
    }
    return node;
  }

  build() {
    this.root.replaceChildren();
    const props = this.resolve(this.schema).properties || {};
    for (const [name, sub] of Object.entries(props)) {
      if (this.skip.has(name)) continue;
      const s = this.resolve(sub);
      if (s.type !== "object" || !s.properties) continue;
      const box = this._section(name, s, 0);
      this.root.append(box);
    }
    for (const [key, where] of Object.entries(this.hoist)) {
      const f = this.fields.get(key);
      if (!f) continue;
      const [slot, label] = Array.isArray(where) ? where : [where, null];
      if (label) f.row.querySelector("label").firstChild.textContent = label;
      slot.append(f.row);
    }
    // a section whose every field went elsewhere is not shown
    for (const box of this.sections.values()) {
      if (!box.querySelector(".field")) box.hidden = true;
    }
    this.updateVisibility();
  }

  _section(key, s, depth) {
    const summary = el("summary", {}, el("span", { class: "sec-name", text: `[${key}]` }));
    if (s.description) {
      const first = s.description.split("\n")[0].replace(/``/g, "").replace(/^\[[^\]]*\]:\s*/, "");
      summary.append(el("span", { class: "sec-desc", text: first }));
    }
    const box = el("details", { class: `section depth-${depth}`, "data-section": key }, summary);
    box.append(el("p", { class: "field-error section-error", "data-error-for": key }));
    this.sections.set(key, box);
    for (const [name, sub] of Object.entries(s.properties)) {
      const fk = `${key}.${name}`;
      const field = this._field(fk, name, sub, depth);
      if (field) box.append(field);
    }
    return box;
  }

  _field(key, name, sub, depth) {
    let s = this.resolve(sub);
    let nullable = false;
    if (s.anyOf) {
      const others = s.anyOf.filter((a) => a.type !== "null");
      nullable = others.length < s.anyOf.length;
      if (others.length === 1) {
        const { anyOf, ...rest } = s;
        s = { ...this.resolve(others[0]), ...rest };
      }
    }
    if (s.const !== undefined) return null;
    if (s.type === "object" && s.properties) return this._section(key, s, depth + 1);

    const description = sub.description || s.description || "";
    const unit = unitOf(name, description);
    let def = getPath(this.initial, key);
    if (def === undefined) def = s.default !== undefined ? s.default : sub.default;
    const id = `f-${key.replace(/\./g, "-")}`;
    const label = el("label", { for: id, text: name });
    if (unit) label.append(el("span", { class: "unit", text: ` ${unit}` }));
    const err = el("span", { class: "field-error", "data-error-for": key });
    const row = el("div", { class: "field", "data-key": key, title: description });
    const field = { key, name, schema: s, nullable, row, err, kind: "", inputs: [] };

    if (s.enum) {
      field.kind = "enum";
      const sel = el("select", { id, "data-key": key });
      if (nullable) sel.append(el("option", { value: "", text: "(default)" }));
      for (const v of s.enum) sel.append(el("option", { value: String(v), text: String(v) }));
      sel.value = def === null || def === undefined ? "" : String(def);
      field.inputs = [sel];
      row.append(label, sel);
    } else if (s.type === "boolean") {
      if (nullable) {
        field.kind = "tristate";
        const sel = el("select", { id, "data-key": key });
        for (const [v, t] of [["", "(default)"], ["true", "true"], ["false", "false"]]) {
          sel.append(el("option", { value: v, text: t }));
        }
        sel.value = def === null || def === undefined ? "" : String(def);
        field.inputs = [sel];
        row.append(label, sel);
      } else {
        field.kind = "bool";
        const box = el("input", { id, type: "checkbox", "data-key": key });
        box.checked = Boolean(def);
        field.inputs = [box];
        row.append(label, box);
      }
    } else if (s.type === "number" || s.type === "integer") {
      field.kind = s.type === "integer" ? "int" : "number";
      const input = el("input", {
        id, type: "number", "data-key": key, inputmode: "decimal",
        step: s.type === "integer" ? "1" : "any",
        min: s.minimum ?? s.exclusiveMinimum, max: s.maximum ?? s.exclusiveMaximum,
        placeholder: nullable ? "default" : undefined,
      });
      input.value = def === null || def === undefined ? "" : String(def);
      field.inputs = [input];
      row.append(label, input);
    } else if (s.type === "array" && s.prefixItems && s.prefixItems.length === 2 &&
               s.prefixItems.every((p) => p.type === "number")) {
      field.kind = "pair";
      const names = key.endsWith("origin") && key.startsWith("geo") ? ["lat", "lon"] : ["N", "E"];
      const pair = el("span", { class: "pair" });
      field.inputs = s.prefixItems.map((p, i) => {
        const input = el("input", {
          id: i === 0 ? id : `${id}-${i}`, type: "number", step: "any", "data-key": key,
          "data-index": String(i), "aria-label": `${key} ${names[i]}`, placeholder: names[i],
          min: p.minimum, max: p.maximum,
        });
        input.value = Array.isArray(def) ? String(def[i]) : "";
        field.itemSchemas = s.prefixItems;
        pair.append(input);
        return input;
      });
      row.append(label, pair);
    } else {
      field.kind = "json";
      const ta = el("textarea", { id, rows: "2", "data-key": key, spellcheck: "false" });
      ta.value = def === undefined ? "" : JSON.stringify(def);
      field.inputs = [ta];
      row.append(label, ta);
    }
    if (description) row.append(el("small", { class: "desc", text: description }));
    row.append(err);
    for (const input of field.inputs) {
      input.addEventListener("input", () => this._changed(field));
      input.addEventListener("change", () => this._changed(field));
    }
    this.fields.set(key, field);
    return row;
  }

  _changed(field) {
    this.clearError(field.key);
    try {
      const v = this.read(field);
      const problem = this.check(field, v);
      if (problem) this.setError(field.key, problem);
    } catch (e) {
      this.setError(field.key, e.message);
    }
    if (field.key === "guidance.law") this.updateVisibility();
    this.onChange(field.key);
  }

  check(field, v) {
    if (v === undefined || v === null) return "";
    if (field.kind === "number" || field.kind === "int") return rangeProblem(v, field.schema);
    if (field.kind === "pair") {
      for (let i = 0; i < 2; i++) {
        const p = rangeProblem(v[i], field.itemSchemas[i]);
        if (p) return `${i === 0 ? "first" : "second"} value ${p}`;
      }
    }
    return "";
  }

  /** The field's value (undefined: left empty, the scenario default applies). */
  read(field) {
    const [a, b] = field.inputs;
    switch (field.kind) {
      case "enum":
        return a.value === "" ? undefined : a.value;
      case "tristate":
        return a.value === "" ? undefined : a.value === "true";
      case "bool":
        return a.checked;
      case "number":
      case "int": {
        if (a.value.trim() === "") {
          if (a.validity && a.validity.badInput) throw new Error("not a number");
          return undefined;
        }
        const v = Number(a.value);
        if (!isFinite(v)) throw new Error("not a number");
        if (field.kind === "int" && !Number.isInteger(v)) throw new Error("must be an integer");
        return v;
      }
      case "pair": {
        if (a.value.trim() === "" && b.value.trim() === "") return undefined;
        const v = [Number(a.value), Number(b.value)];
        if (a.value.trim() === "" || b.value.trim() === "" || !v.every(isFinite)) {
          throw new Error("needs two numbers");
        }
        return v;
      }
      default: {
        const text = a.value.trim();
        if (text === "") return undefined;
        try {
          return JSON.parse(text);
        } catch {
          throw new Error("not valid JSON");
        }
      }
    }
  }

  get(key) {
    const f = this.fields.get(key);
    return f ? this.read(f) : undefined;
  }

  set(key, value) {
    const f = this.fields.get(key);
    if (!f) return;
    const [a, b] = f.inputs;
    if (f.kind === "bool") a.checked = Boolean(value);
    else if (f.kind === "pair") {
      a.value = Array.isArray(value) ? String(value[0]) : "";
      b.value = Array.isArray(value) ? String(value[1]) : "";
    } else if (f.kind === "json") a.value = value === undefined ? "" : JSON.stringify(value);
    else a.value = value === undefined || value === null ? "" : String(value);
    this._changed(f);
  }

  /** The scenario dict of the form (without [path]); throws on a field that does not parse. */
  values() {
    const out = {};
    let bad = null;
    for (const f of this.fields.values()) {
      let v;
      try {
        v = this.read(f);
      } catch (e) {
        this.setError(f.key, e.message);
        bad = bad || `${f.key}: ${e.message}`;
        continue;
      }
      if (v === undefined || v === null) continue;
      setPath(out, f.key, v);
    }
    if (bad) throw new Error(`scenario form: ${bad}`);
    return out;
  }

  /** Every field to its default, then the values of `scenario` (a scenario dict) if given. */
  reset(scenario = {}) {
    for (const f of this.fields.values()) {
      let v = getPath(scenario, f.key);
      if (v === undefined) v = getPath(this.initial, f.key);
      if (v === undefined) v = f.schema.default;
      this.set(f.key, v === null ? undefined : v);
    }
  }

  /** The guidance law's own table is shown; the Lapierre keys only with that law. */
  updateVisibility() {
    const law = this.get("guidance.law") || "lapierre";
    const lawField = this.fields.get("guidance.law");
    const laws = lawField ? lawField.schema.enum || [] : [];
    for (const [key, box] of this.sections) {
      const m = /^guidance\.(\w+)$/.exec(key);
      if (m && laws.includes(m[1])) box.hidden = m[1] !== law;
    }
    for (const f of this.fields.values()) {
      const parts = f.key.split(".");
      if (parts.length === 2 && parts[0] === "guidance" &&
          !["law", "rate_hz"].includes(parts[1])) {
        f.row.hidden = law !== "lapierre";
      }
    }
  }

  setError(key, text) {
    const f = this.fields.get(key);
    if (!f) return;
    f.err.textContent = text;
    f.row.classList.add("invalid");
    for (const i of f.inputs) i.setAttribute("aria-invalid", "true");
  }

  clearError(key) {
    const f = this.fields.get(key);
    if (!f) return;
    f.err.textContent = "";
    f.row.classList.remove("invalid");
    for (const i of f.inputs) i.removeAttribute("aria-invalid");
  }

  clearErrors() {
    for (const k of this.fields.keys()) this.clearError(k);
    for (const box of this.sections.values()) box.querySelector(".section-error").textContent = "";
  }

  /**
   * Show a server message next to the field it names ("...: guidance.k1: must be ...").
   * Returns the field's key, or null when the message names no field of the form.
   */
  showServerError(message) {
    const re = /([A-Za-z_]\w*(?:\.\w+)+|[A-Za-z_]\w*)\s*:/g;
    let m;
    while ((m = re.exec(message)) !== null) {
      let key = m[1];
      while (key.includes(".")) {
        if (this.fields.has(key)) {
          const problem = message.slice(m.index + m[0].length).trim();
          this.setError(key, problem || message);
          const f = this.fields.get(key);
          for (let p = f.row.parentElement; p; p = p.parentElement) {
            if (p.tagName === "DETAILS") p.open = true;
          }
          f.row.scrollIntoView({ block: "nearest" });
          return key;
        }
        key = key.slice(0, key.lastIndexOf("."));
      }
      const box = this.sections.get(key);
      if (box) { // a problem of the section as a whole (u_min >= u_max)
        box.querySelector(".section-error").textContent =
          message.slice(m.index + m[0].length).trim() || message;
        box.open = true;
        box.scrollIntoView({ block: "nearest" });
        return key;
      }
    }
    return null;
  }
}
