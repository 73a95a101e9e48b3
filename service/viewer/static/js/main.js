// The fusionnav viewer: stored maps, click-to-plan, and every robot live from /v1/live.
import { getImage, getJson, postForm, postJson, setToken, streamEvents, token } from "./api.js";
import { VelocityChart } from "./charts.js";
import { MapView } from "./view.js";

const $ = (id) => document.getElementById(id);
const TRAIL_POINTS = 5000;
const FINAL = new Set(["succeeded", "failed", "cancelled"]);

const view = new MapView($("view"));
const charts = {
  v: new VelocityChart($("chart-v"), "v", "m/s"),
  w: new VelocityChart($("chart-w"), "omega", "rad/s"),
};
const state = {
  maps: [],
  mapId: null,
  mode: "plan", // "plan": clicks set start then goal; "goal": a click sends the selected robot
  plan: { start: null, goal: null, result: null },
  robots: new Map(), // id -> {robot, trail, sessionId}
  selected: null,
  frames: [], // arrival times of the last frames [ms]
  seq: 0,
};
window.fusionnav = { view, state }; // for the browser tests and the console

// ------------------------------------------------------------------ messages
function say(text, info = false) {
  const el = $("message");
  el.textContent = text;
  el.className = info ? "info" : "";
}

function fail(err) { say(err.status ? `${err.status}: ${err.message}` : String(err.message)); }

const fmt = (v, digits = 2) => (v === null || v === undefined ? "–" : Number(v).toFixed(digits));

// ------------------------------------------------------------------ maps
async function loadMaps(select = null) {
  const { maps } = await getJson("v1/maps");
  state.maps = maps;
  const sel = $("map-select");
  sel.replaceChildren(...maps.map((m) => new Option(
    `${m.name || m.id.slice(0, 12)} (${m.width}×${m.height})`, m.id)));
  const wanted = select || state.mapId || (maps.length ? maps[maps.length - 1].id : null);
  if (wanted) await showMap(wanted);
  else say("no stored map yet: upload one", true);
}

async function showMap(id) {
  const info = state.maps.find((m) => m.id === id);
  if (!info) return;
  const image = await getImage(`v1/maps/${encodeURIComponent(id)}.png`);
  state.mapId = id;
  $("map-select").value = id;
  $("map-info").textContent = `${info.width}×${info.height} cells of ${info.resolution} m, ` +
    `origin (${info.origin.x}, ${info.origin.y}) m`;
  clearPlan();
  view.setMap(info, image);
}

async function upload(event) {
  event.preventDefault();
  const files = [...$("upload-file").files];
  if (!files.length) return say("choose a map file (YAML + image, PGM/PNG or .map)");
  const yaml = files.find((f) => /\.ya?ml$/i.test(f.name));
  const main = yaml || files[0];
  const form = new FormData();
  form.append("file", main, main.name);
  const image = files.find((f) => f !== main);
  if (yaml && image) form.append("image", image, image.name);
  const res = $("upload-res").value;
  const url = res ? `v1/maps?resolution=${encodeURIComponent(res)}` : "v1/maps";
  try {
    const info = await postForm(url, form);
    say(`uploaded ${info.name || info.id}`, true);
    await loadMaps(info.id);
  } catch (err) { fail(err); }
}

// ------------------------------------------------------------------ planning
function clearPlan() {
  state.plan = { start: null, goal: null, result: null };
  $("plan-metrics").hidden = true;
  $("plan-extra").textContent = "";
  view.invalidate();
}

function options() {
  return { robot_radius: Number($("radius").value) || 0,
    safety_margin: Number($("margin").value) || 0 };
}

async function planClick(x, y) {
  const p = state.plan;
  if (!p.start || p.goal) {
    state.plan = { start: [x, y], goal: null, result: null };
    say("start set: click the goal", true);
    return view.invalidate();
  }
  p.goal = [x, y];
  view.invalidate();
  try {
    const result = await postJson("v1/plan", {
      map_id: state.mapId, start: { x: p.start[0], y: p.start[1] },
      goal: { x, y }, planner: $("planner").value, options: options(),
    });
    if (state.plan !== p) return;
    p.result = result;
    showMetrics(result);
    say("", true);
  } catch (err) { fail(err); }
  view.invalidate();
}

function showMetrics(r) {
  const rows = [["raw path", r.stats.path], ["key points", r.stats.key_points],
    ["smoothed", r.stats.smoothed]];
  $("plan-metrics").tBodies[0].replaceChildren(...rows.map(([name, s]) => {
    const tr = document.createElement("tr");
    for (const v of [name, fmt(s.length), s.turns, fmt(s.min_clearance, 3)]) {
      tr.append(Object.assign(document.createElement("td"), { textContent: v }));
    }
    return tr;
  }));
  $("plan-metrics").hidden = false;
  $("plan-extra").textContent = `${r.planner}: planned in ${fmt(r.planning_time_ms, 1)} ms ` +
    `(search ${fmt(r.search_time_ms, 1)} ms), ${r.expanded} nodes expanded, ` +
    `${r.key_points.length} key points${r.fallback ? ", fallback" : ""}`;
}

function drawPlan(ctx, v) {
  const { start, goal, result } = state.plan;
  if (result) {
    const pts = (list) => list.map((q) => [q.x, q.y]);
    v.polyline(ctx, pts(result.path), "rgba(120,120,120,0.9)", 1.5);
    v.polyline(ctx, pts(result.smoothed), "#1a56db", 3);
    for (const q of result.key_points) v.dot(ctx, q.x, q.y, 4, "#f59e0b", "#7c4a03");
  }
  if (start) v.dot(ctx, start[0], start[1], 6, "#16a34a", "#064e1b");
  if (goal) v.dot(ctx, goal[0], goal[1], 6, "#dc2626", "#5c0a0a");
}

// ------------------------------------------------------------------ robots
function onFrame(frame) {
  const now = performance.now();
  state.frames.push(now);
  while (state.frames.length && state.frames[0] < now - 2000) state.frames.shift();
  state.seq = frame.seq;
  const seen = new Set();
  for (const robot of frame.robots) {
    seen.add(robot.robot_id);
    let entry = state.robots.get(robot.robot_id);
    if (!entry) {
      entry = { robot, trail: [], sessionId: null };
      state.robots.set(robot.robot_id, entry);
    }
    if (robot.session_id && robot.session_id !== entry.sessionId) {
      entry.sessionId = robot.session_id;
      entry.trail = [];
      seedTrail(robot.robot_id, robot.session_id);
    }
    entry.robot = robot;
    const pose = robot.pose;
    if (pose && robot.state && !FINAL.has(robot.state)) {
      const last = entry.trail[entry.trail.length - 1];
      if (!last || Math.hypot(pose.x - last[0], pose.y - last[1]) > 0.01) {
        entry.trail.push([pose.x, pose.y]);
        if (entry.trail.length > TRAIL_POINTS) entry.trail.splice(0, TRAIL_POINTS / 2);
      }
    }
    if (robot.robot_id === state.selected) chartSample(frame.stamp, robot);
  }
  for (const id of [...state.robots.keys()]) if (!seen.has(id)) state.robots.delete(id);
  if (!state.selected && frame.robots.length) select(frame.robots[0].robot_id);
  if (!state.mapId) {
    const onMap = frame.robots.find((r) => r.map_id);
    if (onMap) showMap(onMap.map_id).catch(fail);
  }
  renderRobots();
  view.invalidate();
}

async function seedTrail(id, sessionId) {
  try {
    const detail = await getJson(`v1/robots/${encodeURIComponent(id)}`);
    const entry = state.robots.get(id);
    if (!entry || entry.sessionId !== sessionId || !detail.trajectory) return;
    entry.trail = detail.trajectory.map((p) => [p.x, p.y]).concat(entry.trail);
  } catch { /* the live trail still grows */ }
}

function chartSample(stamp, robot) {
  if (!robot.pose) return;
  const lim = robot.limits;
  const cmd = robot.command || [null, null];
  charts.v.add(stamp, robot.pose.v, cmd[0], lim ? [lim.max_speed, lim.min_speed] : []);
  charts.w.add(stamp, robot.pose.omega, cmd[1],
    lim ? [lim.max_yaw_rate, -lim.max_yaw_rate] : []);
  charts.v.draw();
  charts.w.draw();
}

function select(id) {
  state.selected = id;
  charts.v.clear();
  charts.w.clear();
  renderRobots();
}

function renderRobots() {
  const body = $("robots").tBodies[0];
  const rows = [...state.robots.values()].map(({ robot }) => {
    const tr = document.createElement("tr");
    tr.dataset.robot = robot.robot_id;
    tr.className = robot.robot_id === state.selected ? "selected" : "";
    const cells = [robot.robot_id + (robot.online ? "" : " (offline)"), robot.state || "idle",
      fmt(robot.distance_remaining), robot.pose ? fmt(robot.pose.v) : "–"];
    for (const v of cells) tr.append(Object.assign(document.createElement("td"), { textContent: v }));
    return tr;
  });
  body.replaceChildren(...rows);
  const entry = state.robots.get(state.selected);
  $("mode-goal").disabled = !entry || !state.mapId;
  $("cancel").disabled = !entry;
  const r = entry && entry.robot;
  $("robot-info").textContent = !r ? "" :
    `${r.robot_id}: ${r.state || "idle"}${r.reason ? ` (${r.reason})` : ""}` +
    (r.pose ? `, at (${fmt(r.pose.x)}, ${fmt(r.pose.y)}) m, ${fmt(r.pose.theta)} rad` : "") +
    (r.travelled !== null && r.travelled !== undefined ?
      `, travelled ${fmt(r.travelled)} m in ${fmt(r.elapsed, 1)} s` : "") +
    (r.key_point !== null && r.key_point !== undefined ?
      `, key point ${r.key_point + 1}/${r.path.length}` : "") +
    (r.missed_periods ? `, ${r.missed_periods} periods missed` : "") +
    (r.warnings && r.warnings.length ? `; link warnings: ${r.warnings.join(", ")}` : "");
}

function drawRobots(ctx, v) {
  for (const { robot, trail } of state.robots.values()) {
    if (robot.map_id && robot.map_id !== state.mapId) continue;
    const selected = robot.robot_id === state.selected;
    v.polyline(ctx, trail, selected ? "#059669" : "#10b981", 2);
    if (robot.path.length && !FINAL.has(robot.state)) {
      v.polyline(ctx, robot.path, "#7c3aed", 2, [6, 4]);
      robot.path.forEach(([x, y], i) => {
        if (i === robot.key_point) v.dot(ctx, x, y, 7, "rgba(249,115,22,0.35)", "#f97316");
        else v.dot(ctx, x, y, 2.5, "#7c3aed");
      });
    }
    if (robot.goal) {
      const [gx, gy] = robot.goal, s = v.px(7);
      ctx.strokeStyle = "#7c3aed";
      ctx.lineWidth = v.px(2.5);
      ctx.beginPath();
      ctx.moveTo(gx - s, gy - s); ctx.lineTo(gx + s, gy + s);
      ctx.moveTo(gx - s, gy + s); ctx.lineTo(gx + s, gy - s);
      ctx.stroke();
    }
    for (const [x, y, r] of robot.obstacles) {
      ctx.beginPath();
      ctx.arc(x, y, Math.max(r, v.px(3)), 0, 2 * Math.PI);
      ctx.fillStyle = "rgba(220,38,38,0.45)";
      ctx.fill();
      ctx.strokeStyle = "#b91c1c";
      ctx.lineWidth = v.px(1);
      ctx.stroke();
    }
    const p = robot.pose;
    if (!p) continue;
    const radius = Math.max(robot.radius || 0.2, v.px(4));
    ctx.beginPath();
    ctx.arc(p.x, p.y, radius, 0, 2 * Math.PI);
    ctx.fillStyle = robot.online ? "rgba(5,150,105,0.55)" : "rgba(120,120,120,0.55)";
    ctx.fill();
    ctx.strokeStyle = selected ? "#f59e0b" : "#064e3b";
    ctx.lineWidth = v.px(selected ? 3 : 1.5);
    ctx.stroke();
    ctx.beginPath();
    ctx.moveTo(p.x, p.y);
    ctx.lineTo(p.x + radius * 1.4 * Math.cos(p.theta), p.y + radius * 1.4 * Math.sin(p.theta));
    ctx.strokeStyle = "#111";
    ctx.lineWidth = v.px(2);
    ctx.stroke();
    ctx.save(); // the label upright in screen space
    const [sx, sy] = v.worldToScreen(p.x, p.y);
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.font = "12px system-ui, sans-serif";
    ctx.fillStyle = "#fff";
    ctx.fillText(robot.robot_id, sx + 10, sy - 10);
    ctx.restore();
  }
}

async function sendGoal(x, y) {
  const id = state.selected;
  setMode("plan");
  const o = options();
  try {
    const r = await postJson(`v1/robots/${encodeURIComponent(id)}/navigate`, {
      map_id: state.mapId, goal: { x, y }, planner: $("planner").value, options: o,
      controller: o,
    });
    say(`${id}: driving to (${fmt(x)}, ${fmt(y)}), ${fmt(r.status.distance_remaining)} m`,
      true);
  } catch (err) { fail(err); }
}

async function cancel() {
  try {
    await postJson(`v1/robots/${encodeURIComponent(state.selected)}/cancel`, {});
    say(`${state.selected}: cancelled`, true);
  } catch (err) { fail(err); }
}

function setMode(mode) {
  state.mode = mode;
  $("mode-plan").classList.toggle("active", mode === "plan");
  $("mode-goal").classList.toggle("active", mode === "goal");
  if (mode === "goal") say(`click the goal of ${state.selected}`, true);
}

// ------------------------------------------------------------------ wiring
function liveState(s) {
  const badge = $("live-status");
  badge.className = `badge ${s === "ok" ? "ok" : "bad"}`;
  badge.textContent = s === "ok" ? "live" : `live: ${s}`;
}

setInterval(() => {
  const badge = $("live-status");
  if (badge.classList.contains("ok")) {
    badge.textContent = `live ${(state.frames.length / 2).toFixed(0)} Hz`;
  }
}, 1000);

view.layers.push(drawPlan, drawRobots);
view.onClick = (x, y) => {
  if (!state.mapId) return say("no map shown");
  if (state.mode === "goal" && state.selected) sendGoal(x, y);
  else planClick(x, y);
};
view.onMove = (x, y) => { $("cursor").textContent = `x ${fmt(x)} m, y ${fmt(y)} m`; };
$("map-select").addEventListener("change", (e) => showMap(e.target.value).catch(fail));
$("fit").addEventListener("click", () => view.fit());
$("upload").addEventListener("submit", upload);
$("mode-plan").addEventListener("click", () => setMode("plan"));
$("mode-goal").addEventListener("click", () => setMode("goal"));
$("clear-plan").addEventListener("click", clearPlan);
$("cancel").addEventListener("click", cancel);
// pointerdown on the table body: its rows are rebuilt with every frame, so a click (down and up
// on the same element) could miss
$("robots").tBodies[0].addEventListener("pointerdown", (e) => {
  const row = e.target.closest("tr[data-robot]");
  if (row) select(row.dataset.robot);
});
const fromUrl = new URLSearchParams(location.hash.slice(1)).get("token");
if (fromUrl) { // /viewer#token=...: keep it for this tab only, out of the address bar
  setToken(fromUrl);
  history.replaceState(null, "", location.pathname + location.search);
}
$("token").value = token();
let restart = null;
function connect() {
  if (restart) restart();
  restart = streamEvents("v1/live", onFrame, liveState);
}
$("token").addEventListener("change", (e) => {
  setToken(e.target.value.trim());
  connect();
  loadMaps().catch(fail);
});
connect();
loadMaps().catch(fail);
