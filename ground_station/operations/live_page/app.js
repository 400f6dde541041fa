// The live view's page: a thin client of mc-gs serve. It draws /api/map once per
// mission and applies the frames pushed on /api/live; every action is a POST after a
// confirmation. The hooks a test drives are data-* attributes (design.md, "Live view").
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const STALE_MS = 1000;
const TEAM_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf"];
const R_EARTH = 6378137.0;

const view = { map: null, mission: undefined, lastFrameMs: 0, frameLink: "stale", socket: null,
               seenEvents: 0, pending: null, mayAct: true, box: null, probed: {} };

const $ = (sel) => document.querySelector(sel);

function el(tag, attrs = {}, parent = null) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}

// Map coordinates: [lon, lat] on Web Mercator when the plan has an origin, else [east, north].
function project(p) {
  if (view.map && view.map.crs === "wgs84") {
    const lat = (p[1] * Math.PI) / 180;
    return [R_EARTH * (p[0] * Math.PI) / 180, -R_EARTH * Math.log(Math.tan(Math.PI / 4 + lat / 2))];
  }
  return [p[0], -p[1]];
}

function uavPoint(u) {
  return u.lon_deg !== undefined ? project([u.lon_deg, u.lat_deg]) : project([u.east_m, u.north_m]);
}

function pathOf(coords, close) {
  return coords.map((c, i) => (i ? "L" : "M") + project(c).map((v) => v.toFixed(2)).join(" ")).join(" ")
    + (close ? " Z" : "");
}

function fitBox(features) {
  const pts = [];
  for (const f of features) {
    if (f.properties.kind === "fence") continue;       // the map is the mission's, not the fence's
    const g = f.geometry;
    const list = g.type === "Point" ? [g.coordinates] : g.type === "Polygon" ? g.coordinates[0] : g.coordinates;
    for (const c of list) pts.push(project(c));
  }
  if (!pts.length) return [-50, -50, 100, 100];
  const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const pad = 0.08 * Math.max(x1 - x0, y1 - y0, 20);
  return [x0 - pad, y0 - pad, x1 - x0 + 2 * pad, y1 - y0 + 2 * pad];
}

function teamColour(team) {
  return TEAM_COLOURS[(team ?? 0) % TEAM_COLOURS.length];
}

function clear(id) {
  const g = document.getElementById(id);
  while (g.firstChild) g.removeChild(g.firstChild);
  return g;
}

function drawMap(map) {
  view.map = map;
  view.mayAct = map.may_act;
  $("#who").textContent = map.who ? `as ${map.who}${map.may_act ? "" : " (viewer)"}` : "";
  document.body.classList.toggle("viewer", !map.may_act);
  for (const id of ["buildings", "paths", "walls", "constellations", "fleet", "tiles"]) clear(id);
  view.box = fitBox(map.features);
  $("#map").setAttribute("viewBox", view.box.join(" "));
  const unit = view.box[2] / 400;            // one screen pixel, about
  $("#map").style.setProperty("--unit", unit);
  const poses = {};
  for (const f of map.features) {
    const p = f.properties, g = f.geometry;
    if (p.kind === "building") {
      el("path", { d: pathOf(g.coordinates[0], true), class: "building" }, $("#buildings"));
    } else if (p.kind === "wall") {
      el("path", { d: pathOf(g.coordinates), class: "wall todo", "data-segment": p.segment,
                   "stroke-width": 3 * unit }, $("#walls"));
    } else if (p.kind === "path") {
      el("path", { d: pathOf(g.coordinates), class: "plan-path", stroke: teamColour(p.team),
                   "stroke-width": unit, "stroke-dasharray": `${4 * unit} ${3 * unit}` }, $("#paths"));
      const [x, y] = project(g.coordinates[0]);             // where the UAV takes off and lands
      el("rect", { x: x - 2.5 * unit, y: y - 2.5 * unit, width: 5 * unit, height: 5 * unit, class: "home",
                   stroke: teamColour(p.team), "stroke-width": unit }, $("#paths"));
    } else if (p.kind === "fence") {
      el("path", { d: pathOf(g.coordinates[0], true), class: "fence", "stroke-width": unit }, $("#paths"));
    } else if (p.kind === "pose") {
      (poses[p.constellation] = poses[p.constellation] || { segment: p.segment, team: p.team, pts: [] })
        .pts.push(g.coordinates);
    }
  }
  for (const [cid, c] of Object.entries(poses)) {
    const g = el("g", { "data-constellation": cid, "data-captured": "false", "data-segment": c.segment,
                        class: "constellation" }, $("#constellations"));
    el("path", { d: pathOf(c.pts), class: "baseline", "stroke-width": unit }, g);
    for (const pt of c.pts) {
      const [x, y] = project(pt);
      el("circle", { cx: x, cy: y, r: 2 * unit, fill: teamColour(c.team) }, g);
    }
    const [x, y] = project(c.pts[0]);
    const label = el("text", { x: x + 3 * unit, y: y - 3 * unit, "font-size": 9 * unit, class: "label" }, g);
    label.textContent = cid;
  }
  const select = $("#team");
  while (select.options.length > 1) select.remove(1);
  for (const t of map.teams) select.add(new Option(`team ${t.id} (UAVs ${t.uavs.join(", ")})`, t.id));
  drawTiles();
}

// An optional tile layer (mc-gs serve --tiles URL): only with an origin, off by default.
function drawTiles() {
  const g = clear("tiles");
  if (!view.map.tiles || view.map.crs !== "wgs84") return;
  const [x0, y0, w] = view.box;
  const world = 2 * Math.PI * R_EARTH;
  const z = Math.max(0, Math.min(19, Math.round(Math.log2((world / w) * 3))));
  const n = 2 ** z, size = world / n;
  const tx = (x) => Math.floor((x + world / 2) / size), ty = (y) => Math.floor((y + world / 2) / size);
  for (let i = tx(x0); i <= tx(x0 + w); i++) {
    for (let j = ty(y0); j <= ty(y0 + view.box[3]); j++) {
      const href = view.map.tiles.replace("{z}", z).replace("{x}", i).replace("{y}", j);
      el("image", { href, x: i * size - world / 2, y: j * size - world / 2, width: size, height: size }, g);
    }
  }
}

function uavGlyph(u) {
  let g = document.querySelector(`[data-uav="${u.id}"]`);
  if (!g) {
    const unit = view.box ? view.box[2] / 400 : 1;
    g = el("g", { "data-uav": u.id, class: "uav unplaced" }, $("#fleet"));
    el("path", { d: `M ${6 * unit} 0 L ${-4 * unit} ${-4 * unit} L ${-2 * unit} 0 L ${-4 * unit} ${4 * unit} Z`,
                 fill: teamColour(u.team), class: "arrow" }, g);
    const t = el("text", { x: 6 * unit, y: -6 * unit, "font-size": 10 * unit, class: "label" }, g);
    t.textContent = u.id;
  }
  return g;
}

function applyUav(u) {
  const g = uavGlyph(u);
  if (u.north_m === undefined) return;
  const [x, y] = uavPoint(u);
  const arrow = g.querySelector(".arrow");
  // SVG's x is east and y south: a NED heading h turns the arrow (drawn east) by h - 90 deg.
  arrow.setAttribute("transform", `translate(${x} ${y}) rotate(${u.heading_deg - 90})`);
  g.querySelector("text").setAttribute("transform", `translate(${x} ${y})`);
  const attrs = { "data-phase": u.phase, "data-north-m": u.north_m, "data-east-m": u.east_m,
                  "data-battery-pct": u.battery_pct, "data-t-s": u.t_s, "data-heading-deg": u.heading_deg,
                  "data-localization": u.localization, "data-age-s": u.age_s, "data-alt-m": u.alt_m };
  for (const [k, v] of Object.entries(attrs)) g.setAttribute(k, v);
  g.classList.toggle("old", u.age_s > 1.0);
  g.classList.remove("unplaced");
}

function row(u) {
  const sep = u.separation_m === undefined ? "" : `${u.separation_m} m${u.separation_ok ? "" : " !"}`;
  const battery = u.battery_pct === undefined || u.battery_pct < 0 ? "" : `${u.battery_pct.toFixed(0)} %`;
  const cells = [u.id + (u.role === "leader" ? " (L)" : ""), u.team ?? "", u.phase ?? "", battery,
                 u.age_s === null || u.age_s === undefined ? "never" : `${u.age_s.toFixed(1)} s`,
                 u.localization ?? "", u.speed_m_s === undefined ? "" : `${u.speed_m_s.toFixed(1)} m/s`, sep];
  const tr = document.createElement("tr");
  tr.setAttribute("data-uav-row", u.id);
  tr.className = (u.battery_low ? "low " : "") + (u.separation_ok === false ? "close " : "")
    + (u.link_ok === false ? "lost" : "");
  for (const c of cells) tr.appendChild(document.createElement("td")).textContent = c;
  return tr;
}

function applyMission(m) {
  if (m.id !== view.mission) {
    view.mission = m.id;
    loadMap();
  }
  $("#mission").textContent = m.id ? `${m.id} (${m.scene})` : "no mission";
  const state = $("[data-mission-state]");
  state.setAttribute("data-mission-state", m.state);
  state.textContent = m.state;
  $("#time-left").textContent = m.time_left_s !== undefined
    ? `${m.captured.length}/${m.constellations} captured, about ${Math.ceil(m.time_left_s / 60)} min left` : "";
  const captured = new Set(m.captured || []);
  const failed = new Set(m.failed || []);
  const segments = {};
  for (const g of document.querySelectorAll("[data-constellation]")) {
    const cid = Number(g.getAttribute("data-constellation"));
    const s = captured.has(cid) ? "captured" : failed.has(cid) ? "failed" : "todo";
    g.setAttribute("data-captured", captured.has(cid) ? "true" : "false");
    g.setAttribute("class", `constellation ${s}`);
    const seg = g.getAttribute("data-segment");
    const was = segments[seg];
    segments[seg] = was === "failed" || s === "failed" ? "failed" : was === "todo" || s === "todo" ? "todo" : s;
  }
  for (const w of document.querySelectorAll("path.wall")) {
    w.setAttribute("class", `wall ${segments[w.getAttribute("data-segment")] || "todo"}`);
  }
  const teams = $("#teams");
  teams.replaceChildren(...(m.teams || []).map((t) => {
    const div = document.createElement("div");
    div.className = "team";
    div.setAttribute("data-team", t.id);
    div.innerHTML = `<span>team ${t.id}</span><progress max="${t.constellations}" value="${t.captured}"></progress>`
      + `<span>${t.captured}/${t.constellations}, ${Math.round(t.time_left_s)} s left</span>`;
    return div;
  }));
}

function applyEvents(events) {
  const list = $("#events");
  for (const e of events) {
    if (e.seq <= view.seenEvents) continue;
    view.seenEvents = e.seq;
    const li = document.createElement("li");
    li.className = e.kind;
    const when = e.t_s !== undefined && e.t_s !== null ? `t=${e.t_s.toFixed(1)} ` : "";
    const who = e.uav ? `UAV ${e.uav} ` : "";
    li.textContent = `${when}${who}${e.kind}${e.constellation !== null && e.constellation >= 0 ? " c" + e.constellation : ""}: ${e.detail}`;
    list.insertBefore(li, list.firstChild);
    while (list.children.length > 100) list.removeChild(list.lastChild);
  }
}

function applyFrame(frame) {
  view.lastFrameMs = Date.now();
  view.frameLink = frame.link;
  applyMission(frame.mission);
  for (const u of frame.uavs) applyUav(u);
  $("#uavs tbody").replaceChildren(...frame.uavs.map(row));
  applyEvents(frame.events);
  showLink();
  if (window.mcLatencies) {              // a benchmark's probe: bus to page, where t_s is wall time
    window.mcFrames += 1;
    for (const u of frame.uavs) {
      if (u.t_s && u.t_s !== view.probed[u.id]) window.mcLatencies.push(Date.now() / 1000 - u.t_s);
      view.probed[u.id] = u.t_s;
    }
  }
}

function showLink() {
  const fresh = Date.now() - view.lastFrameMs < STALE_MS && view.socket && view.socket.readyState === 1;
  const ok = fresh && view.frameLink === "ok";
  const link = $("[data-link]");
  link.setAttribute("data-link", ok ? "ok" : "stale");
  link.textContent = ok ? "link ok" : fresh ? "fleet silent" : "server lost";
}

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const socket = new WebSocket(`${scheme}://${location.host}/api/live`);
  view.socket = socket;
  socket.onmessage = (e) => applyFrame(JSON.parse(e.data));
  socket.onclose = () => {
    showLink();
    setTimeout(connect, 1000);             // a restarted server: back by itself
  };
}

async function loadMap() {
  try {
    const r = await fetch("/api/map", { credentials: "same-origin" });
    if (r.status === 401) return say((await r.json()).message, false);
    drawMap(await r.json());
    view.mission = view.map.mission;
  } catch (err) {
    say(`map: ${err}`, false);
  }
}

function say(text, ok) {
  const m = $("#message");
  m.textContent = text;
  m.setAttribute("data-message", ok ? "ok" : "refused");
  m.className = ok ? "ok" : "refused";
}

async function post(url, body, type) {
  try {
    const r = await fetch(url, { method: "POST", credentials: "same-origin", body,
                                 headers: { "Content-Type": type } });
    const doc = await r.json();
    say(doc.message, doc.ok);
  } catch (err) {
    say(`${url}: ${err}`, false);
  }
}

function team() {
  const v = $("#team").value;
  return v === "" ? null : Number(v);
}

function ask(text, run) {
  view.pending = run;
  $("#confirm-text").textContent = text;
  $("#confirm").hidden = false;
}

function setUp() {
  for (const b of document.querySelectorAll("button[data-action]")) {
    const action = b.getAttribute("data-action");
    if (action === "upload") continue;
    b.addEventListener("click", () => {
      const whom = team() === null ? "every team" : `team ${team()}`;
      const body = JSON.stringify({ command: action, team: team() });
      ask(action === "swap" ? `Swap the batteries of ${whom}? (on the ground only)` : `${action} ${whom}?`,
          () => post(action === "swap" ? "/api/swap" : "/api/command", body, "application/json"));
    });
  }
  $("#upload").addEventListener("submit", (e) => {
    e.preventDefault();
    const file = $("#plan-file").files[0];
    if (!file) return say("choose a plan file first", false);
    const id = $("#mission-id").value.trim();
    ask(`Upload ${file.name} to the UAVs it names?`, async () =>
      post("/api/plan" + (id ? `?mission=${encodeURIComponent(id)}` : ""), await file.text(), "application/json"));
  });
  $("[data-confirm]").addEventListener("click", () => {
    $("#confirm").hidden = true;
    const run = view.pending;
    view.pending = null;
    if (run) run();
  });
  $("[data-cancel]").addEventListener("click", () => {
    $("#confirm").hidden = true;
    view.pending = null;
  });
  setInterval(showLink, 200);
  loadMap();
  connect();
}

document.addEventListener("DOMContentLoaded", setUp);
